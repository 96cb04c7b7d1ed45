# Regression suite: an AGC gauge correction. At t = 2 s the gauge control of F5 opens the exit gauge by
# 0.01 mm within 0.1 s (a step, as the loopers see it); mass flow and the tensions around F5 must recover.
name: agc-step-thin
description: "thin schedule, F5 exit gauge +0.01 mm in 0.1 s at t = 2 s, 10 s"
schedule: thin.yaml
duration_s: 10.0
record_every: 10
controllers: [hinf, ismc-hinf, h2hinf, ismc-h2hinf]
disturbances:
  - {channel: exit_thickness_mm, stands: [F5], start_s: 2.0, signal: {kind: ramp, rate_per_s: 0.1, duration_s: 0.1}}
