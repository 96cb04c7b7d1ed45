# Section 5 of the paper: looper 4 alone (sigma_{i-1}, sigma_{i+1}, V_R^{i+1} held), theta_r = 20 deg,
# sigma_r = 8 MPa; from t = 1 s the persistent disturbances of Figures 5-7 and band-limited white noise
# in [-0.5, 0.5] on both actuator references.
# Signal time: each signal's clock reads tau = t - start_s (time_origin: start, the default), so at
# t = 1 s the sines below stand at phases 3, 0 and 0 rad. The paper writes them in absolute time t,
# which puts them at 13, 7 and 20 rad there; paper-fig5-absolute.yaml runs them with those phases.
name: paper-fig5
description: "Figures 5-7: w_xi, w_omega and actuator noise from t = 1 s on looper 4 (signal clocks from t = 1 s), five controllers"
schedule: paper-table2.yaml
looper: 4
duration_s: 10.0
control_period_s: 0.001
seeds: [0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15]
controllers: [pid, hinf, ismc-hinf, h2hinf, ismc-h2hinf]
disturbances:
  # w_xi = -0.4 - 0.4 (sin(10 tau + 3) + sin(7 tau)) cm/s, tau = t - 1 s
  - {channel: w_xi_cm_s, loopers: [4], start_s: 1.0, signal: {kind: constant, value: -0.4}}
  - {channel: w_xi_cm_s, loopers: [4], start_s: 1.0, signal: {kind: sine, amplitude: -0.4, frequency_rad_s: 10.0, phase_rad: 3.0}}
  - {channel: w_xi_cm_s, loopers: [4], start_s: 1.0, signal: {kind: sine, amplitude: -0.4, frequency_rad_s: 7.0}}
  # w_omega = 0.2 sin(20 tau) kN*m
  - {channel: w_omega_knm, loopers: [4], start_s: 1.0, signal: {kind: sine, amplitude: 0.2, frequency_rad_s: 20.0}}
  # e_t, e_v: band-limited white noise, min -0.5, max 0.5 (kN*m and cm/s, the units of the references)
  - {channel: e_t_knm, loopers: [4], start_s: 1.0, signal: {kind: noise, low: -0.5, high: 0.5, sample_period_s: 0.01}}
  - {channel: e_v_cm_s, loopers: [4], start_s: 1.0, signal: {kind: noise, low: -0.5, high: 0.5, sample_period_s: 0.01}}
