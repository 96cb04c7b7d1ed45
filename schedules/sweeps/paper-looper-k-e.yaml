# The paper's looper (paper-fig5: looper 4 of Table 2 alone, section 5's disturbances and noise) on plants
# whose deformation resistance K (both stands by one factor) and Young's modulus E are off by up to 20 % and
# 30 %: the two parameters of eq (21) the paper's design is most sensitive to (sigma's rate goes with E/L, the
# slips with K). Every controller is designed at the nominal schedule; each member's set-up model still
# believes the nominal one.
name: paper-looper-k-e
description: "paper-fig5's looper under ±20 % K and ±30 % E, every controller designed at the nominal schedule"
scenario: paper-fig5
vary:
  - stands.deformation_resistance_mpa=±20%
  - strip.youngs_modulus_mpa=±30%
samples: 1000
controllers: [pid, hinf, ismc-hinf, h2hinf, ismc-h2hinf]
seed: 15
