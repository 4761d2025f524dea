# Wheel-slip noise: each wheel's ground contact moves by (1 + n) times what the wheel turned,
# n ~ N(0, 1 %) redrawn every 100 ms. The encoders (and so the firmware odometry) do not see it,
# so odometry drifts from ground truth (condition C4).
name: slip
description: "1 % per-wheel multiplicative slip noise"
seed: 1
slip:
  sigma: 0.01
  period_s: 0.1
