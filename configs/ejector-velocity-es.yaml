# Table I, right column: maximise the ball speed at the end of the stroke (eq. 21)
# under a constant arm torque of 1.4 N·m.
# Here with the (μ/ρ, λ) evolution strategy of section 5.2 (the paper runs it on the Hunt platform only);
# the budget is cut so that a run takes a few seconds.
name: ejector-velocity-es
description: planar ejector, maximum final velocity (Table I), evolution strategy
mechanism:
  name: ejector
  objective: final_velocity
  options:
    stroke_points: 101        # configurations checked along the stroke u ∈ [0, L]
parameters:                   # our bounds: the paper gives none for the ejector
  x: {lower: -10.0, upper: 10.0, unit: cm}
  z: {lower: 0.0, upper: 20.0, unit: cm}
  l: {lower: 2.0, upper: 20.0, unit: cm}
start: {x: -2.0, z: 12.0, l: 12.0}     # the paper's start point
penalty:
  G: {x: -2.0, z: 12.0, l: 12.0}       # feasible reference point of the bisection
  slope: 100.0                         # the paper's slope (footnote 12)
  eps:
    jv: 6.0e-3     # m², |J_v| floor (eq. 22): not in the paper, read off Table I (docs/ejector.md)
    ju: 1.0e-3     # m, J_u floor: the arm pushes, never pulls (eq. 23)
  iter_max: 20                         # the paper's iter_M (footnote 7)
  distance: scaled                     # d measured in bound ranges
  bisection_tol: 1.0e-6
optimizer:                         # section 5.2: (μ/ρ, λ) evolution strategy, the paper's settings
  name: es
  parents: 20                      # μ
  offspring: 200                   # λ
  rho: 2                           # discrete recombination of two parents
  selection: comma                 # comma or plus
  sigma0: 0.1                      # initial step, fraction of each range
  sigma_min: 1.0e-12               # floor of the step sizes (unit coordinates)
  max_generations: 100             # at most 20 000 designs: a few seconds
  stall_generations: 20            # or no better design for 20 generations
  stall_tol: 1.0e-9                # (objective units) smaller gains do not count
seed: 1
output: results
