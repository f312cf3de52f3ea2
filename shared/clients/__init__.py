"""Clients of a running cell: applications that join the bus and import
``shared`` and no agent: ``demo`` and ``eval`` (they start the agents as
processes and drive them over the bus, so that what they measure is what a
user deploys), the shell's ``command``, re-reasoning (``rereason``) and the
live Foxglove view (``view``)."""
