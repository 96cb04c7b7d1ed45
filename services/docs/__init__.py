"""``make docs``: every result table and figure of the README, written from fresh runs.

The README marks each generated part with ``<!-- docs:NAME -->`` ... ``<!-- /docs:NAME -->``; between the
markers only ``millsim docs`` writes. ``millsim docs --check`` renders the same parts and compares them with
the README, numbers within the tolerance each part declares, so a test fails when the README says what the
current code does not give.
"""
