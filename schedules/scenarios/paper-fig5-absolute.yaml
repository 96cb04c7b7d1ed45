# paper-fig5 with the paper's absolute-time phases: the formulas of section 5 are written in the
# scenario's time t (time_origin: absolute), so at t = 1 s, when they start, the sines stand at
# phases 13, 7 and 20 rad, as in the paper, instead of 3, 0 and 0 in paper-fig5. The noise keeps its
# clock from t = 1 s, so both scenarios draw the same noise realisations: only the phases differ.
name: paper-fig5-absolute
description: "paper-fig5 with the paper's absolute-time phases: w_xi = -0.4 - 0.4 (sin(10 t + 3) + sin 7t), w_omega = 0.2 sin 20t from t = 1 s"
schedule: paper-table2.yaml
looper: 4
duration_s: 10.0
control_period_s: 0.001
seeds: [0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15]
controllers: [pid, hinf, ismc-hinf, h2hinf, ismc-h2hinf]
disturbances:
  # w_xi(t) = -0.4 - 0.4 (sin(10 t + 3) + sin(7 t)) cm/s
  - {channel: w_xi_cm_s, loopers: [4], start_s: 1.0, signal: {kind: constant, value: -0.4}}
  - {channel: w_xi_cm_s, loopers: [4], start_s: 1.0, time_origin: absolute, signal: {kind: sine, amplitude: -0.4, frequency_rad_s: 10.0, phase_rad: 3.0}}
  - {channel: w_xi_cm_s, loopers: [4], start_s: 1.0, time_origin: absolute, signal: {kind: sine, amplitude: -0.4, frequency_rad_s: 7.0}}
  # w_omega(t) = 0.2 sin(20 t) kN*m
  - {channel: w_omega_knm, loopers: [4], start_s: 1.0, time_origin: absolute, signal: {kind: sine, amplitude: 0.2, frequency_rad_s: 20.0}}
  # e_t, e_v: band-limited white noise, min -0.5, max 0.5, as in paper-fig5
  - {channel: e_t_knm, loopers: [4], start_s: 1.0, signal: {kind: noise, low: -0.5, high: 0.5, sample_period_s: 0.01}}
  - {channel: e_v_cm_s, loopers: [4], start_s: 1.0, signal: {kind: noise, low: -0.5, high: 0.5, sample_period_s: 0.01}}
