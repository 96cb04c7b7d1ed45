"""Batch runs: a bounded run queue in front of a process pool, faster than real time.

A run is one scenario under each of its controller sets and noise seeds, in one worker process
(``worker``), which also writes the run's MCAP archive (``run_archive``) and computes its KPIs
(``millsim.runner.compare_controllers``). The server process only books (``queue``): every accepted run
is written to ``<archive_dir>/<id>.json`` before it is acknowledged, picked up again after a restart,
and resubmitted if its worker process dies, so no accepted run is lost. When ``max_queued_runs`` runs
wait, ``submit`` refuses with ``QueueFull`` and a retry hint. Requests are validated before they are
queued (``requests``).

Statuses: ``queued`` -> ``running`` (with ``progress`` 0..1) -> ``done`` | ``failed`` | ``cancelled``.
"""
