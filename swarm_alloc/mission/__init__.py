"""The mission: what a mission file says, read once and checked (pure core: no sockets, no asyncio).

    model             the flyable mission (fleet, classes, sites, timing, learning) and its work units
    scenario_export   the simulated fleet's scenario file written from a mission (truth, faults)

Imports nothing of the rest of ``swarm_alloc`` but ``errors``.
"""
