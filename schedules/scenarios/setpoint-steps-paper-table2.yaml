# Regression suite: setpoint steps. The operator raises looper 2's angle, looper 4's tension and lowers
# looper 6's angle; the feed-forward follows the new trim and the controllers track the new references.
name: setpoint-steps-paper-table2
description: "paper-table2 schedule, theta_2 20 -> 24 deg at 2 s, sigma_4 8 -> 9 MPa at 5 s, theta_6 20 -> 17 deg at 8 s, 12 s"
schedule: paper-table2.yaml
duration_s: 12.0
record_every: 10
kpi_window_start_s: 2.0
controllers: [hinf, ismc-hinf, h2hinf, ismc-h2hinf]
events:
  - {kind: setpoint, time_s: 2.0, looper: 2, theta_deg: 24.0}
  - {kind: setpoint, time_s: 5.0, looper: 4, sigma_mpa: 9.0}
  - {kind: setpoint, time_s: 8.0, looper: 6, theta_deg: 17.0}
