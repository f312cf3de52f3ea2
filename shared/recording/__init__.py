"""Recording the bus to MCAP and playing it back.

Every sample on ``oracle/**`` goes to one MCAP channel per key (message
encoding ``msgpack`` for the cell's payloads), with the Zenoh key, the full
Zenoh encoding and the schema name and version in the channel metadata, so
that replay puts back exactly what was on the wire.

Modules: :mod:`.writer` (crash-safe file writing), :mod:`.recorder` (Zenoh →
writer), :mod:`.replay` (file → Zenoh, timed by :mod:`.clock`, driven from
:mod:`.terminal`), :mod:`.recover` (truncated files → indexed files),
:mod:`.info`, :mod:`.export_foxglove` (conversions in :mod:`shared.foxglove_bridge`),
:mod:`.filters` (key include/exclude), :mod:`.well_known` (names shared by
all of them), :mod:`.errors`, :mod:`.cli`.
"""
