"""Clients of a running cell: start the agents as processes and drive them
over the bus (``demo``, ``eval``), so that what they measure is what a user
deploys."""
