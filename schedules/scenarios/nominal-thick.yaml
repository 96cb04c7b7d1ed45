# Regression suite: the thick schedule with no disturbance. The trim is an equilibrium of the closed loop,
# so every deviation KPI must stay at zero; anything else is a broken trim, feed-forward or controller.
name: nominal-thick
description: "thick schedule, no disturbance, 8 s plant-wide"
schedule: thick.yaml
duration_s: 8.0
record_every: 10
kpi_window_start_s: 0.0
controllers: [hinf, ismc-hinf, h2hinf, ismc-h2hinf]
