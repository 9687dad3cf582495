# Dexterity against size on the 6-DoF Hunt platform: the GDI of Table II (maximised) against the
# radius of the sphere about the base centre that holds the robot in every pose, √(RB² + (H/2)²) +
# LI + LS (minimised; docs/multiobjective.md says why this measure). Both extended past the
# assembly border from one border point with their own slopes.
name: hunt-front
description: Hunt platform, GDI against the radius of its envelope
mechanism:
  name: hunt
  objectives: [gdi, envelope]
  options:
    cube_side_mm: 60.0              # the workspace of configs/hunt.yaml: 1125 poses
    grid: 5
    orientations_deg: [-15.0, 0.0, 15.0]
    solver: newton
parameters:                         # Table II bounds
  zc:    {lower: 100.0, upper: 500.0, unit: mm}
  LI:    {lower: 50.0,  upper: 300.0, unit: mm}
  LS:    {lower: 50.0,  upper: 300.0, unit: mm}
  RB:    {lower: 50.0,  upper: 200.0, unit: mm}
  RP:    {lower: 50.0,  upper: 200.0, unit: mm}
  H:     {lower: 10.0,  upper: 100.0, unit: mm}
  alpha: {lower: 0.0,   upper: 20.0,  unit: deg}
  beta:  {lower: 0.0,   upper: 50.0,  unit: deg}
  psi:   {lower: 5.0,   upper: 50.0,  unit: deg}
  LC:    {lower: 1.0e-10, upper: 1.0, unit: 1/mm}
penalty:
  G: {zc: 300.0, LI: 200.0, LS: 200.0, RB: 100.0, RP: 100.0, H: 50.0, alpha: 10.0, beta: 10.0, psi: 10.0, LC: 0.01}
  slope: {gdi: 100.0, envelope: 1000.0}   # % and mm per unit of scaled distance past the border
  eps:
    det: 1.0e-3
  iter_max: 20
  distance: scaled
  bisection_tol: 1.0e-6
hypervolume_reference: {gdi: 0.0, envelope: 810.0}   # every design of the box beats it (envelope ≤ 806 mm)
optimizer:
  name: nsga2
  pop_size: 40
  max_evaluations: 3000
  polish_ends: true
seed: 1
output: results
