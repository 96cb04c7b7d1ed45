# Plant-wide regression: AGC gauge corrections on the medium schedule. At t = 2 s the gauge control of F4
# opens its exit gauge by 0.02 mm within 0.1 s, at t = 5 s that of F2 closes its gauge by 0.03 mm: mass
# flow and forward slip change at both stands, so every looper upstream must take up a speed change.
# Isolated and plant-wide mixed designs side by side (issue 14).
name: plantwide-agc
description: "medium schedule, F4 exit gauge +0.02 mm at t = 2 s and F2 -0.03 mm at t = 5 s, each in 0.1 s, 10 s"
schedule: medium.yaml
duration_s: 10.0
record_every: 10
controllers: [ismc-h2hinf, plant-ismc-h2hinf]
disturbances:
  - {channel: exit_thickness_mm, stands: [F4], start_s: 2.0, signal: {kind: ramp, rate_per_s: 0.2, duration_s: 0.1}}
  - {channel: exit_thickness_mm, stands: [F2], start_s: 5.0, signal: {kind: ramp, rate_per_s: -0.3, duration_s: 0.1}}
