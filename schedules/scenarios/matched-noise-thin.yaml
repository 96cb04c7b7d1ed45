# Regression suite: only the matched disturbances, on every looper: a constant torque bias and a slow
# speed sine on the actuator references, plus band-limited noise. The ISMC term (eqs 25-26) rejects them.
name: matched-noise-thin
description: "thin schedule, e_t = 0.5 kN*m + noise, e_v = 0.5 sin(2 (t - 1)) cm/s + noise on every looper from t = 1 s, 12 s"
schedule: thin.yaml
duration_s: 12.0
record_every: 10
seeds: [0, 1]
controllers: [hinf, ismc-hinf, h2hinf, ismc-h2hinf]
disturbances:
  - {channel: e_t_knm, loopers: all, start_s: 1.0, signal: {kind: constant, value: 0.5}}
  - {channel: e_v_cm_s, loopers: all, start_s: 1.0, signal: {kind: sine, amplitude: 0.5, frequency_rad_s: 2.0}}
  - {channel: e_t_knm, loopers: all, start_s: 1.0, signal: {kind: noise, low: -0.2, high: 0.2, sample_period_s: 0.01}}
  - {channel: e_v_cm_s, loopers: all, start_s: 1.0, signal: {kind: noise, low: -0.2, high: 0.2, sample_period_s: 0.01}}
