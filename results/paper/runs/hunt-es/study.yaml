name: hunt-es
description: Hunt platform, GDI with the characteristic length as a parameter (Table
  III), evolution strategy
mechanism:
  name: hunt
  objective: gdi
  options:
    cube_side_mm: 60.0
    grid: 5
    orientations_deg:
    - -15.0
    - 0.0
    - 15.0
    solver: newton
    kernel: compiled
    chunk_designs: 64
parameters:
  zc:
    lower: 100.0
    upper: 500.0
    unit: mm
  LI:
    lower: 50.0
    upper: 300.0
    unit: mm
  LS:
    lower: 50.0
    upper: 300.0
    unit: mm
  RB:
    lower: 50.0
    upper: 200.0
    unit: mm
  RP:
    lower: 50.0
    upper: 200.0
    unit: mm
  H:
    lower: 10.0
    upper: 100.0
    unit: mm
  alpha:
    lower: 0.0
    upper: 20.0
    unit: deg
  beta:
    lower: 0.0
    upper: 50.0
    unit: deg
  psi:
    lower: 5.0
    upper: 50.0
    unit: deg
  LC:
    lower: 1.0e-10
    upper: 1.0
    unit: 1/mm
start: null
penalty:
  G:
    zc: 300.0
    LI: 200.0
    LS: 200.0
    RB: 100.0
    RP: 100.0
    H: 50.0
    alpha: 10.0
    beta: 10.0
    psi: 10.0
    LC: 0.01
  slope: 100.0
  eps:
    det: 0.001
  iter_max: 20
  nr_tol: 1.0e-10
  extension: linear
  bound: null
  distance: scaled
  bisection_tol: 1.0e-06
  max_bisections: 60
optimizer:
  name: es
  polish: false
  polish_evaluations: 3000
  polish_step: 0.02
  parents: 20
  offspring: 200
  rho: 2
  selection: comma
  sigma0: 0.1
  sigma_min: 1.0e-12
  tau_global: null
  tau_local: null
  max_evaluations: null
  max_generations: 400
  target: null
  stall_generations: 50
  stall_tol: 1.0e-06
  max_wall_seconds: null
seed: 1
output: results
workers: 1
