# Plant-wide regression: the paper's section-5 disturbances on every looper of the thin schedule, with the
# speed cascade on, so the plant-wide design's model has the cascade in it (issue 14). Isolated and
# plant-wide mixed designs side by side.
name: plantwide-thin
description: "thin schedule, speed cascade on, w_xi, w_omega and actuator noise of section 5 on all loopers from t = 1 s, 20 s"
schedule: thin.yaml
duration_s: 20.0
record_every: 10
seed: 3
speed_cascade: true
controllers: [ismc-h2hinf, plant-ismc-h2hinf]
disturbances:
  - {channel: w_xi_cm_s, loopers: all, start_s: 1.0, signal: {kind: constant, value: -0.4}}
  - {channel: w_xi_cm_s, loopers: all, start_s: 1.0, signal: {kind: sine, amplitude: -0.4, frequency_rad_s: 10.0, phase_rad: 3.0}}
  - {channel: w_xi_cm_s, loopers: all, start_s: 1.0, signal: {kind: sine, amplitude: -0.4, frequency_rad_s: 7.0}}
  - {channel: w_omega_knm, loopers: all, start_s: 1.0, signal: {kind: sine, amplitude: 0.2, frequency_rad_s: 20.0}}
  - {channel: e_t_knm, loopers: all, start_s: 1.0, signal: {kind: noise, low: -0.5, high: 0.5, sample_period_s: 0.01}}
  - {channel: e_v_cm_s, loopers: all, start_s: 1.0, signal: {kind: noise, low: -0.5, high: 0.5, sample_period_s: 0.01}}
