# The medium schedule plant-wide (six loopers coupled through the shared stands, section 5's disturbances on
# every looper) under stand and looper uncertainty: each stand's deformation resistance by its own factor
# (the flow-stress model's estimate, temperature-driven, is the least certain figure of a schedule), the
# loopers' inertia and torque-regulator time constant and the strip's Young's modulus by common factors.
name: medium-plantwide
description: "medium plant-wide: K of each stand ±15 %, looper inertia ±20 %, ATR time constant ±30 %, E ±30 %"
scenario: paper-disturbances-medium
vary:
  - stands.*.deformation_resistance_mpa=±15%
  - loopers.inertia_kg_m2=±20%
  - loopers.atr_time_constant_s=±30%
  - strip.youngs_modulus_mpa=±30%
samples: 200
controllers: [pid, hinf, ismc-hinf, h2hinf, ismc-h2hinf]
seed: 15
