# Regression suite: the paper's section-5 disturbances on all six loopers of the thin schedule.
name: paper-disturbances-thin
description: "thin schedule, w_xi, w_omega and actuator noise of section 5 on all loopers from t = 1 s, 12 s"
schedule: thin.yaml
duration_s: 12.0
record_every: 10
seeds: [0, 1]
controllers: [hinf, ismc-hinf, h2hinf, ismc-h2hinf]
disturbances:
  # section 5 of the paper on every looper: w_xi = -0.4 - 0.4 (sin(10 tau + 3) + sin(7 tau)) cm/s,
  # w_omega = 0.2 sin(20 tau) kN*m, band-limited white noise in [-0.5, 0.5] on both actuator references;
  # tau = t - start_s, the time since each signal starts (time_origin: start, the default)
  - {channel: w_xi_cm_s, loopers: all, start_s: 1.0, signal: {kind: constant, value: -0.4}}
  - {channel: w_xi_cm_s, loopers: all, start_s: 1.0, signal: {kind: sine, amplitude: -0.4, frequency_rad_s: 10.0, phase_rad: 3.0}}
  - {channel: w_xi_cm_s, loopers: all, start_s: 1.0, signal: {kind: sine, amplitude: -0.4, frequency_rad_s: 7.0}}
  - {channel: w_omega_knm, loopers: all, start_s: 1.0, signal: {kind: sine, amplitude: 0.2, frequency_rad_s: 20.0}}
  - {channel: e_t_knm, loopers: all, start_s: 1.0, signal: {kind: noise, low: -0.5, high: 0.5, sample_period_s: 0.01}}
  - {channel: e_v_cm_s, loopers: all, start_s: 1.0, signal: {kind: noise, low: -0.5, high: 0.5, sample_period_s: 0.01}}
