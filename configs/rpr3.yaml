# The planar 3-RPR robot (prismatic legs actuated): maximise its global dexterity index, the mean
# of 1/κ₂(J) over a required workspace of 5 × 5 × 5 poses (x, y ∈ [−40, 40] mm, φ ∈ [−20, 20]°),
# J's angular column divided by L = 100 mm. Every pose must close with 1/κ₂ ≥ ε and the legs
# within their stroke [60, 260] mm. docs/parallel.md.
name: rpr3
description: planar 3-RPR robot, GDI over a required workspace (workspace protocol, compiled engine)
mechanism:
  name: rpr3
  objective: gdi
  options:
    workspace:
      grid: {x: [-40.0, 40.0, 20.0], y: [-40.0, 40.0, 20.0], phi: [-20.0, 20.0, 10.0]}
    characteristic_length: 100.0    # mm
    rho_min: 60.0                   # mm, the legs' stroke
    rho_max: 260.0
parameters:
  Rb:   {lower: 100.0, upper: 300.0, unit: mm}
  rp:   {lower: 20.0,  upper: 150.0, unit: mm}
  beta: {lower: -90.0, upper: 90.0,  unit: deg}
penalty:
  G: {Rb: 200.0, rp: 60.0, beta: 30.0}
  slope: 100.0                      # % of GDI per unit of scaled distance
  eps:
    inverse_condition: 1.0e-3       # 1/κ₂(J) at every pose: away from parallel singularities
  iter_max: 20
  distance: scaled
  bisection_tol: 1.0e-6
optimizer:
  name: cma
  sigma0: 0.2
  max_evaluations: 2000
seed: 1
output: results
