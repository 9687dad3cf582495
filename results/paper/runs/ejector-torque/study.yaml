name: ejector-torque
description: planar ejector, minimum of the maximum torque (Table I)
mechanism:
  name: ejector
  objective: max_torque
  options:
    ball_radius_m: 0.07
    ball_mass_kg: 0.3
    stroke_m: 0.2
    slope_deg: 30.0
    gravity_m_s2: 9.81
    final_speed_m_s: 0.4
    torque_n_m: 1.4
    stroke_points: 101
    kernel: compiled
parameters:
  x:
    lower: -10.0
    upper: 10.0
    unit: cm
  z:
    lower: 0.0
    upper: 20.0
    unit: cm
  l:
    lower: 2.0
    upper: 20.0
    unit: cm
start:
  x: -2.0
  z: 12.0
  l: 12.0
penalty:
  G:
    x: -2.0
    z: 12.0
    l: 12.0
  slope: 100.0
  eps:
    jv: 0.006
    ju: 0.001
    det_scaled: 0.001
    global: 0.001
  iter_max: 20
  nr_tol: 1.0e-10
  extension: linear
  bound: null
  distance: scaled
  bisection_tol: 1.0e-06
  max_bisections: 60
optimizer:
  name: simplex
  initial_step: 0.1
  restart_step: 0.05
  restarts: 5
  restart_tol: 1.0e-06
  xatol: 1.0e-06
  fatol: 1.0e-08
  adaptive: true
  max_evaluations: 4000
  max_generations: null
  target: null
  stall_generations: null
  stall_tol: 0.0
  max_wall_seconds: null
seed: 1
output: results
workers: 1
