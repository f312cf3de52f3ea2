"""The arm agent: the simulated workcell (Franka, table, object library), IK,
Ruckig planning, the pick cycle and its safety checks, on the bus.

Its errors are drawn in :mod:`arm_agent.errors`.
"""
