# Low-level realism that makes mass changes visible (condition C10 / C9 flavour): Coulomb and
# viscous wheel friction, 1 % slip, 30 ms latency, and case B's payload.
name: realistic
description: "case B + friction + 1 % slip + 30 ms latency"
seed: 1
uncertainty:
  delta_mass_kg: {kind: constant, value: 3.0}
  inertia_scales_with_mass: true
friction:
  coulomb_nm: 0.5
  viscous_nm_s: 0.05
slip:
  sigma: 0.01
latency:
  delay_ms: 30.0
  jitter_ms: 5.0
