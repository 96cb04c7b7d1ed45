# The paper's looper with the actuators off their design values: the torque (ATR) and speed (ASR) regulators
# up to 50 % slower or faster than the 10 ms and 40 ms the designs assume, and zero to two control periods of
# computation delay. The designs are the nominal ones; a delay the design did not expect is what a change of
# controller hardware or a slower bus does to a mill.
name: actuators-delay
description: "paper-fig5's looper: ATR and ASR time constants ±50 %, computation delay 0 to 2 periods"
scenario: paper-fig5
vary:
  - loopers.atr_time_constant_s=±50%
  - stands.asr_time_constant_s=±50%
  - control_delay_periods=0..2
samples: 300
controllers: [pid, hinf, ismc-hinf, h2hinf, ismc-h2hinf]
seed: 15
