# The 6-UPS Gough–Stewart platform (leg lengths actuated): maximise its global dexterity index,
# the mean of 1/κ₂(J) over a required workspace of 3⁶ = 729 poses: the reference point (the
# platform's centre, h0 = 0) over x, y ∈ [−30, 30] mm and z ∈ [−20, 20] mm from home, with
# rx, ry, rz ∈ [−10, 10]° at every position, J's angular columns divided by L = 100 mm. Every
# pose must close with 1/κ₂ ≥ ε, the legs within their stroke [150, 350] mm and within ±40° of
# their home direction at both joints. docs/parallel-gough-stewart.md.
name: gough-stewart
description: 6-UPS Gough–Stewart platform, GDI over a required workspace (workspace protocol, compiled engine)
mechanism:
  name: gough-stewart
  objective: gdi
  options:
    workspace:
      grid: {x: [-30.0, 30.0, 30.0], y: [-30.0, 30.0, 30.0], z: [-20.0, 20.0, 20.0],
             rx: [-10.0, 10.0, 10.0], ry: [-10.0, 10.0, 10.0], rz: [-10.0, 10.0, 10.0]}
    h0: 0.0                         # mm: the reference point at the platform joints' centre
    characteristic_length: 100.0    # mm
    rho_min: 150.0                  # mm, the legs' stroke
    rho_max: 350.0
    base_joint_max: 40.0            # deg, the joints' cones about the home leg direction
    platform_joint_max: 40.0
parameters:
  Rb: {lower: 100.0, upper: 250.0, unit: mm}
  Rp: {lower: 50.0,  upper: 200.0, unit: mm}
  ab: {lower: 10.0,  upper: 100.0, unit: deg}
  ap: {lower: 10.0,  upper: 100.0, unit: deg}
  H:  {lower: 120.0, upper: 320.0, unit: mm}
penalty:
  G: {Rb: 200.0, Rp: 100.0, ab: 20.0, ap: 20.0, H: 200.0}
  slope: 100.0                      # % of GDI per unit of scaled distance
  eps:
    inverse_condition: 1.0e-3       # 1/κ₂(J) at every pose: away from parallel singularities
  iter_max: 20
  distance: scaled
  bisection_tol: 1.0e-6
optimizer:
  name: cma
  sigma0: 0.2
  max_evaluations: 400
seed: 1
output: results
