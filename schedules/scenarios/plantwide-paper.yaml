# The paper's section-5 disturbances on every looper of the medium schedule: the mixed H2/H-infinity + ISMC
# design (the live mill's controller) and the paper's ISMC + H-infinity, each family's six isolated designs
# against the same family designed plant-wide on the coupled mill (issue 14), side by side.
name: plantwide-paper
description: "medium schedule, w_xi, w_omega and actuator noise of section 5 on all six loopers from t = 1 s, 30 s"
schedule: medium.yaml
duration_s: 30.0
control_period_s: 0.001
seed: 1
controllers: [ismc-h2hinf, plant-ismc-h2hinf, ismc-hinf, plant-ismc-hinf]
disturbances:
  - {channel: w_xi_cm_s, loopers: all, start_s: 1.0, signal: {kind: constant, value: -0.4}}
  - {channel: w_xi_cm_s, loopers: all, start_s: 1.0, signal: {kind: sine, amplitude: -0.4, frequency_rad_s: 10.0, phase_rad: 3.0}}
  - {channel: w_xi_cm_s, loopers: all, start_s: 1.0, signal: {kind: sine, amplitude: -0.4, frequency_rad_s: 7.0}}
  - {channel: w_omega_knm, loopers: all, start_s: 1.0, signal: {kind: sine, amplitude: 0.2, frequency_rad_s: 20.0}}
  - {channel: e_t_knm, loopers: all, start_s: 1.0, signal: {kind: noise, low: -0.5, high: 0.5, sample_period_s: 0.01}}
  - {channel: e_v_cm_s, loopers: all, start_s: 1.0, signal: {kind: noise, low: -0.5, high: 0.5, sample_period_s: 0.01}}
