# Only matched disturbances (they enter through the actuators, eq 9): what ISMC is for.
name: matched-bias
description: "e_t = 0.5 kN*m constant and e_v = 0.5 sin(2 (t - 1)) cm/s from t = 1 s on looper 4"
schedule: paper-table2.yaml
looper: 4
duration_s: 10.0
control_period_s: 0.001
seed: 0
controllers: [pid, hinf, ismc-hinf, h2hinf, ismc-h2hinf]
disturbances:
  - {channel: e_t_knm, loopers: [4], start_s: 1.0, signal: {kind: constant, value: 0.5}}
  - {channel: e_v_cm_s, loopers: [4], start_s: 1.0, signal: {kind: sine, amplitude: 0.5, frequency_rad_s: 2.0}}
