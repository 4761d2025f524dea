# The corrected SMC with gamma0 = 5.5 instead of the paper's 4.5 (docs/controller.md "Recovery"): the
# sweeps (fig5 on nominal, stage, serial-9600, case-b; the 5 trajectories on nominal and stage) recover
# from (0.3, 0.3, 0) 0.2-0.5 s sooner (fig5: 3.9 s
# instead of 4.1) with the on-path figures unchanged. Not the default: the default stays the paper's.
# Use: patrolbot run ... --gains smc-recovery
# The other gains are the paper's (section IV); phi1/phi2 are not in the paper (notes E8: 0.2).
description: "corrected SMC, the paper's gains but gamma0 5.5 (faster recovery), phi 0.2"
gamma1: 0.75      # 1/s, s1 = xe' + gamma1 xe
gamma2: 2.5       # 1/s, s2 = thetae' + gamma2 thetae + gamma0 sgn(vd) ye
gamma0: 5.5       # 1/m (the paper: 4.5)
q1: 1.5           # 1/s, reaching law s' = -Q s - P sat(s/phi)
q2: 0.75          # 1/s
p1: 0.5           # m/s^2
p2: 0.5           # rad/s^2
phi1: 0.2         # m/s, boundary layer of s1; (q1 + p1/phi1) * Ts must be < 1
phi2: 0.2         # rad/s, boundary layer of s2
a_max: 1.0        # m/s^2, clip of the commanded linear acceleration
alpha_max: 3.0    # rad/s^2, clip of the commanded angular acceleration
c_min: 0.2        # lower clamp of cos(thetae) in 1/cos (notes E10)
robust: false     # true adds eta_i = delta_i |F_i| / (1 - delta_i) to P_i (notes E6)
delta1: 0.144     # d_alpha_max / alpha_nom = 0.033 / 0.2288 (Table I)
delta2: 0.104     # d_beta_max / beta_nom = 0.12 / 1.156
v_max: null       # m/s; null = the robot's TransVelMax
w_max: null       # rad/s; null = the robot's RotVelMax
wheel_v_max: null # m/s; null = the robot's MaxVelocity
