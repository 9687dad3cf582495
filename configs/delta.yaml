# Clavel's Delta robot (arm angles actuated): maximise its global dexterity index, the mean of
# 1/κ₂(J) over a required workspace, a box below the base of 7 × 7 × 5 poses (x, y ∈ [−150, 150] mm,
# z ∈ [−500, −300] mm, 50 mm apart: a 300 × 300 × 200 mm pick-and-place volume). Every pose must
# close on the elbow-out branch with |det J_v| ≥ ε (no serial singularity), 1/κ₂ ≥ ε (no parallel
# one) and the arms within θ ∈ [−60°, 90°]; the arms' swept circle fits a frame of radius
# R + La ≤ 550 mm. docs/parallel.md.
name: delta
description: Delta robot, GDI over a required box workspace (workspace protocol, compiled engine)
mechanism:
  name: delta
  objective: gdi
  options:
    workspace:
      grid: {x: [-150.0, 150.0, 50.0], y: [-150.0, 150.0, 50.0], z: [-500.0, -300.0, 50.0]}
    theta_min: -60.0                # deg, the arm's highest angle (θ downward from the base plane)
    theta_max: 90.0                 # deg, its lowest
    reach_max: 550.0                # mm, largest R + La
parameters:
  R:  {lower: 100.0, upper: 300.0, unit: mm}
  r:  {lower: 25.0,  upper: 100.0, unit: mm}
  La: {lower: 150.0, upper: 450.0, unit: mm}
  Lb: {lower: 350.0, upper: 900.0, unit: mm}
penalty:
  G: {R: 200.0, r: 50.0, La: 300.0, Lb: 550.0}
  slope: 100.0                      # % of GDI per unit of scaled distance
  eps:
    det: 1.0e-3                     # |det J_v| = Π cos∠(forearm, arm tangent): serial singularities
    inverse_condition: 1.0e-3       # 1/κ₂(J) at every pose: parallel singularities
  iter_max: 20
  distance: scaled
  bisection_tol: 1.0e-6
optimizer:
  name: cma
  sigma0: 0.2
  max_evaluations: 2000
seed: 1
output: results
