# Regression suite: a set-up speed mismatch. The ASRs of F2 and F5 hold speeds 2 and -1.5 cm/s off the
# set-up from t = 1 s (a matched disturbance of loopers 2 and 5, eq 9): what the ISMC term rejects.
name: speed-mismatch-medium
description: "medium schedule, constant speed error +2 cm/s on F2 and -1.5 cm/s on F5 from t = 1 s, 12 s"
schedule: medium.yaml
duration_s: 12.0
record_every: 10
controllers: [hinf, ismc-hinf, h2hinf, ismc-h2hinf]
disturbances:
  - {channel: e_v_cm_s, stands: [F2], start_s: 1.0, signal: {kind: constant, value: 2.0}}
  - {channel: e_v_cm_s, stands: [F5], start_s: 1.0, signal: {kind: constant, value: -1.5}}
