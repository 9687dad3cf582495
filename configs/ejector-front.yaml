# The trade-off between the two objectives of Table I: the largest arm torque for the 0 → 0.4 m/s
# ramp (minimised) against the ball's final speed under a constant 1.4 N·m torque (maximised).
# Each objective is extended past the assembly border with its own slope (docs/multiobjective.md).
name: ejector-front
description: planar ejector, max torque against final velocity (the front between Table I's two optima)
mechanism:
  name: ejector
  objectives: [max_torque, final_velocity]
  options:
    stroke_points: 101
parameters:                   # the box of the single-objective studies
  x: {lower: -10.0, upper: 10.0, unit: cm}
  z: {lower: 0.0, upper: 20.0, unit: cm}
  l: {lower: 2.0, upper: 20.0, unit: cm}
start: {x: -2.0, z: 12.0, l: 12.0}
penalty:
  G: {x: -2.0, z: 12.0, l: 12.0}       # feasible for both objectives
  slope: {max_torque: 100.0, final_velocity: 100.0}   # N·m and m/s per bound range past the border
  eps:
    jv: 6.0e-3
    ju: 1.0e-3
  iter_max: 20
  distance: scaled
  bisection_tol: 1.0e-6
hypervolume_reference: {max_torque: 1.0, final_velocity: 3.0}   # N·m, m/s: worse than every design of interest
optimizer:
  name: nsga2
  pop_size: 40
  max_evaluations: 4000
  polish_ends: true            # then a simplex on each objective alone from its end of the front (600 of the 4000)
seed: 1
output: results
