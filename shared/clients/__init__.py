"""Clients of a running cell: applications that join the bus and import
``shared`` only (the live Foxglove view, ``view``)."""
