# Regression suite: skid marks. The furnace skids leave colder, harder bands on the slab: every stand sees
# them as bumps of deformation resistance and, through the mill stretch under the higher force, of exit
# gauge, each stand later by the strip's travel time from F1 (the first mark reaches F4 after 13 s, F5 after 15 s).
name: skid-marks-thick
description: "thick schedule, skid marks every 3 s (0.6 s wide): +15 MPa deformation resistance and +0.02 mm gauge on every stand, 16 s"
schedule: thick.yaml
duration_s: 16.0
record_every: 10
controllers: [hinf, ismc-hinf, h2hinf, ismc-h2hinf]
disturbances:
  - {channel: deformation_resistance_mpa, stands: all, start_s: 0.5, signal: {kind: skid-marks, amplitude: 15.0, period_s: 3.0, width_s: 0.6}}
  - {channel: exit_thickness_mm, stands: all, start_s: 0.5, signal: {kind: skid-marks, amplitude: 0.02, period_s: 3.0, width_s: 0.6}}
