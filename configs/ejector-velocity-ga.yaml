# Table I, right column: maximise the ball speed at the end of the stroke (eq. 21)
# under a constant arm torque of 1.4 N·m.
# Here with the binary genetic algorithm of section 5.2 (the paper runs it on the Hunt platform only);
# the budget is cut so that a run takes a few seconds.
# With the paper's GA settings the run often settles short of the simplex optimum here
# (seed 1 stalls at 0.212 N·m and 4.84 m/s against 0.173 and 5.02): binary coding has
# Hamming cliffs, and 200 individuals converge fast on 3 parameters.
name: ejector-velocity-ga
description: planar ejector, maximum final velocity (Table I), genetic algorithm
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
optimizer:                         # section 5.2: binary GA, the paper's settings
  name: ga
  population: 200                  # individuals per generation
  bits: 32                         # bits per parameter over its bounds
  p_tournament: 0.9                # tournament of two keeps the better with this probability
  p_crossover: 1.0                 # every pair of parents is crossed at two points
  p_mutation: 0.01                 # per bit
  elitism: 0                       # the paper mentions none
  include_start: true              # the start point is one individual of the first generation
  max_generations: 100             # at most 20 000 designs: a few seconds
  stall_generations: 40            # or no better design for 40 generations
seed: 1
output: results
