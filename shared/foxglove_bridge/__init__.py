"""The cell's bus samples as Foxglove messages, for the live view and the MCAP export.

:mod:`.convert` turns one message into Foxglove's own schemas (images,
calibrations, annotations, joint states, transforms, poses, log lines, plot
data); :mod:`.topics` maps a sample (key, encoding, payload) to the topics
and messages it shows as; :mod:`.channels` creates the typed channels on
first use; :mod:`.scene` draws the simulated world as 3-D primitives.
"""
