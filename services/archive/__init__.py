"""MCAP archives of runs, the only package that imports mcap: ``writer`` (a writer thread), ``reader``
(summaries and messages, also of files cut short), ``export`` (CSV), ``schemas`` (one JSON Schema per
message kind) and ``metadata`` (what a run's archive records about itself).

One file per run. Messages are JSON (message encoding ``json``) described by JSON Schemas (schema encoding
``jsonschema``), one schema per message kind and one channel per topic, so Foxglove plots every field. The
topic is the Zenoh key the same sample has on the bus, and the log time is the *simulated* time in ns.

Chunks are small and flushed regularly, so a run killed mid-way leaves a file that the reader still reads
up to its last complete chunk. For the same reason the run's metadata (record ``"millsim"``) and
attachments are written first, not at close; close adds a record ``"millsim.archive"`` with the
written/dropped counts, then the summary.
"""
