# Regression suite: a coil change mid-run. The thin coil is followed at t = 6 s by a medium one: the run
# continues at the medium schedule's trim with controllers designed for it, under the same actuator noise.
name: coil-change-thin-medium
description: "thin coil, then a medium coil from t = 6 s; actuator noise in [-0.5, 0.5] on every looper from t = 1 s, 12 s"
schedule: thin.yaml
duration_s: 12.0
record_every: 10
controllers: [hinf, ismc-hinf, h2hinf, ismc-h2hinf]
disturbances:
  - {channel: e_t_knm, loopers: all, start_s: 1.0, signal: {kind: noise, low: -0.5, high: 0.5, sample_period_s: 0.01}}
  - {channel: e_v_cm_s, loopers: all, start_s: 1.0, signal: {kind: noise, low: -0.5, high: 0.5, sample_period_s: 0.01}}
events:
  - {kind: coil-change, time_s: 6.0, schedule: medium.yaml}
