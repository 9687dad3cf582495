# Table III, Genetic column: maximise the Global Dexterity Index (mean of 1/κ over the
# workspace, eq. 26) of the 6-DoF Hunt platform with the paper's binary genetic algorithm (section 5.2).
# Same problem as hunt.yaml; only the optimizer section differs. A full run is about
# 200 designs per generation × a few hundred generations: minutes to tens of minutes.
name: hunt-ga
description: Hunt platform, GDI with the characteristic length as a parameter (Table III), genetic algorithm
mechanism:
  name: hunt
  objective: gdi
  options:
    cube_side_mm: 60.0              # workspace cube centred on (0, 0, zc)
    grid: 5                         # 5×5×5 positions
    orientations_deg: [-15.0, 0.0, 15.0]   # roll and pitch at each position: 1125 poses
    solver: newton                  # generic NR, continued from the home pose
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
  slope: 100.0                      # % of GDI per unit of scaled distance
  eps:
    det: 1.0e-3                     # normalised |det J_v| floor (docs/hunt.md)
  iter_max: 20
  distance: scaled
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
  max_generations: 500             # the paper's best came at generation 407 of its run
  stall_generations: 100           # no better design for 100 generations
  polish: false                    # true: a Nelder–Mead finish from the best design (not in the paper)
seed: 1
output: results
