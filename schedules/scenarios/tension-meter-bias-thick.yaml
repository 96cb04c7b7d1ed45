# Regression suite: a tension-meter bias. From t = 2 s looper 4's tension meter reads 1 MPa high; the
# controller regulates the measurement, so the true tension settles about 1 MPa below its reference.
name: tension-meter-bias-thick
description: "thick schedule, looper 4 tension meter +1 MPa from t = 2 s, actuator noise on every looper from t = 1 s, 12 s"
schedule: thick.yaml
duration_s: 12.0
record_every: 10
controllers: [hinf, ismc-hinf, h2hinf, ismc-h2hinf]
disturbances:
  - {channel: e_t_knm, loopers: all, start_s: 1.0, signal: {kind: noise, low: -0.2, high: 0.2, sample_period_s: 0.01}}
  - {channel: e_v_cm_s, loopers: all, start_s: 1.0, signal: {kind: noise, low: -0.2, high: 0.2, sample_period_s: 0.01}}
events:
  - {kind: tension-meter-bias, time_s: 2.0, looper: 4, bias_mpa: 1.0}
