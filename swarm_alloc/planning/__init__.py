"""From telemetry to a plan and back: the decision core and what it stands on (pure core: no I/O).

    situation   fleet snapshots → the situation {a, b} (capacities with their reasons)
    blockers    why nothing can be planned, per class and per drone
    smoothing   Kalman filters of the sensed demand
    routes      a plan → one waypoint mission per drone (nearest open units, NN + 2-opt)
    decision    the decision core: situation in, plan and review out, answer in, estimate out, and the one
                trigger rule that says when a new cycle starts
    adaptive_loop  the learning benchmark's rounds, driving the same decision core as the station

Imports: ``tp``, ``learning`` and ``mission``; never asyncio, sqlite3, ``link`` or ``sitl_mock``.
"""
