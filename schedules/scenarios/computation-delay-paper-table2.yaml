# Regression suite: one control period of computation delay. The paper's section-5 disturbances on all six
# loopers of the paper-table2 schedule, every shipped design, each command acting one period after the
# sample it is computed from (control_delay_periods: 1).
name: computation-delay-paper-table2
description: "paper-table2 schedule, the section-5 disturbances on all loopers from t = 1 s, commands one period late, 10 s"
schedule: paper-table2.yaml
duration_s: 10.0
record_every: 10
control_delay_periods: 1
seed: 0
controllers: [pid, hinf, ismc-hinf, h2hinf, ismc-h2hinf]
disturbances:
  # section 5 of the paper on every looper: w_xi = -0.4 - 0.4 (sin(10 t + 3) + sin(7 t)) cm/s,
  # w_omega = 0.2 sin(20 t) kN*m, band-limited white noise in [-0.5, 0.5] on both actuator references
  - {channel: w_xi_cm_s, loopers: all, start_s: 1.0, signal: {kind: constant, value: -0.4}}
  - {channel: w_xi_cm_s, loopers: all, start_s: 1.0, signal: {kind: sine, amplitude: -0.4, frequency_rad_s: 10.0, phase_rad: 3.0}}
  - {channel: w_xi_cm_s, loopers: all, start_s: 1.0, signal: {kind: sine, amplitude: -0.4, frequency_rad_s: 7.0}}
  - {channel: w_omega_knm, loopers: all, start_s: 1.0, signal: {kind: sine, amplitude: 0.2, frequency_rad_s: 20.0}}
  - {channel: e_t_knm, loopers: all, start_s: 1.0, signal: {kind: noise, low: -0.5, high: 0.5, sample_period_s: 0.01}}
  - {channel: e_v_cm_s, loopers: all, start_s: 1.0, signal: {kind: noise, low: -0.5, high: 0.5, sample_period_s: 0.01}}
