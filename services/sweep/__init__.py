"""Robustness sweeps in the runtime: ``run`` sends a plan's member groups to an executor (this process, the
local pool or a Dask cluster) and tallies what comes back, ``load`` finds the definition, scenario and
schedule a command or request names, ``report`` writes the JSON summary, the CSV of every member and the
HTML report, ``figures`` draws what the report shows. The physics and the reduction are ``millsim.sweep``'s.
"""
