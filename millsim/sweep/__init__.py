"""Robustness sweeps: many members of one scenario, each on its own perturbed plant, on the batch engine.

``spec`` reads a sweep (which fields vary and how), ``plan`` turns it into members (a seeded Latin
hypercube over the varied fields, each member's schedule and noise seed, the controllers designed once at
the nominal schedule) and checks every corner of the hypercube before any run, ``members`` runs a group of
members on one ``BatchSimulation`` and reduces each to its KPIs as the blocks arrive (``millsim.kpi_stream``),
and ``summary`` turns member outcomes into the distributions a control engineer reads. Running the groups
on processes or a cluster is the runtime's (``services.sweep``).
"""
