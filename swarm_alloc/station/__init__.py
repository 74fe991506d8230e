"""The ground-station application: the async shell around the decision core, and what a session keeps.

    shell       the station: telemetry in, the decision core stepped, missions uploaded, answers asked
    tracking    per-drone state from the link's telemetry: liveness, battery, progress, demand readings
    flight      a plan flown: per-drone missions, concurrent uploads and starts, drones sent home
    autopilot   ArduPilot's start: GUIDED, arm (retried with the vehicle's reason), takeoff, AUTO
    clock       the station clock: real time, or a lockstep fleet's virtual time
    session     a session put together: the store, the estimator (fresh or resumed), the operator
    store       SQLite (WAL): sessions, plans, uploads, ratings, estimator states, events
    operators   who answers the station's questions: the simulated operator, the terminal
    replay      a mission replayed against ``sitl_mock`` in lockstep virtual time
    real_replay  a mission replayed on ArduCopter SITL vehicles, real time × speedup (not lockstep)
    arducopter_fleet  ArduCopter SITL processes started per drone of a mission; a lossy UDP relay
    scenario_export  the simulated fleet's scenario file written from a mission (truth, faults)
    report      ``report.json`` and ``report.html`` of a replay
    jsonable    numpy values → JSON (store, report, console)

Imports the core packages, ``link`` and ``sitl_mock``'s launcher; the console (``web``) is composed in by
``commands``, which pass it as the ``console`` of a run.
"""
