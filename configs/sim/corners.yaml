# One corner of the paper's uncertainty box: the lightest robot the bound allows
# (m = 40.21 kg, delta alpha = +0.0330) with the smallest inertia (I = 1.98 kg m^2,
# delta beta = +0.12). Override the offsets with --set to visit the other corners (C2).
name: corners
description: "uncertainty corner: m 40.21 kg, I 1.98 kg m^2"
uncertainty:
  delta_mass_kg: {kind: constant, value: -5.79}
  delta_inertia_kgm2: {kind: constant, value: -0.205}
