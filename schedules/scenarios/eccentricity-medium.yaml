# Regression suite: backup/work-roll eccentricity. Every stand's gap oscillates at its work-roll rotation
# frequency V_R / (2 pi R_w) (about 3-4 Hz here), which modulates its exit gauge and so the mass flow
# into the next looper.
name: eccentricity-medium
description: "medium schedule, 0.01 mm roll eccentricity on every stand's exit gauge from t = 1 s, 12 s"
schedule: medium.yaml
duration_s: 12.0
record_every: 10
controllers: [hinf, ismc-hinf, h2hinf, ismc-h2hinf]
disturbances:
  - {channel: exit_thickness_mm, stands: all, start_s: 1.0, signal: {kind: eccentricity, amplitude: 0.01}}
