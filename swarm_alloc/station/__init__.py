"""The ground-station application: the async shell around the decision core, and what a session keeps.

    shell       the station: telemetry in, the decision core stepped, missions uploaded, answers asked
    clock       the station clock: real time, or a lockstep fleet's virtual time
    session     a session put together: the store, the estimator (fresh or resumed), the operator
    store       SQLite (WAL): sessions, plans, uploads, ratings, estimator states, events
    operators   who answers the station's questions: the simulated operator, the terminal
    replay      a mission replayed against ``sitl_mock`` in lockstep virtual time
    report      ``report.json`` and ``report.html`` of a replay

Imports the core packages and ``link``; the console (``web``) is composed in by ``commands``.
"""
