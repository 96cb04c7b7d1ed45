# Regression suite: a bumpless switch of every looper from h2hinf to ismc-h2hinf (the mixed design without,
# then with ISMC) at t = 5 s under a constant torque bias; the switch must not kick the tensions, and the
# bias, matched, is rejected after it (controller-switch-medium does the same for the paper's design).
name: controller-switch-mixed-medium
description: "medium schedule, e_t = 0.5 kN*m on every looper from t = 1 s, all loopers h2hinf -> ismc-h2hinf at t = 5 s, 12 s"
schedule: medium.yaml
duration_s: 12.0
record_every: 10
controllers: [h2hinf]
disturbances:
  - {channel: e_t_knm, loopers: all, start_s: 1.0, signal: {kind: constant, value: 0.5}}
events:
  - {kind: controller, time_s: 5.0, looper: 1, controller: ismc-h2hinf}
  - {kind: controller, time_s: 5.0, looper: 2, controller: ismc-h2hinf}
  - {kind: controller, time_s: 5.0, looper: 3, controller: ismc-h2hinf}
  - {kind: controller, time_s: 5.0, looper: 4, controller: ismc-h2hinf}
  - {kind: controller, time_s: 5.0, looper: 5, controller: ismc-h2hinf}
  - {kind: controller, time_s: 5.0, looper: 6, controller: ismc-h2hinf}
