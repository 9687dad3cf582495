# Four-bar path synthesis against transmission quality: the coupler point's squared distance to the
# 18 target points (path_error, minimised) and the worst deviation of the transmission angle from
# 90° over the turn (transmission, minimised: the largest minimum transmission angle); each extended
# past the assembly border with its own slope (docs/multiobjective.md).
name: fourbar-front
description: four-bar path generation against the transmission angle, free timing, full crank turn
mechanism:
  name: planar
  objectives: [path_error, transmission]
  options:
    length_unit: "-"          # the targets' unit
    linkage:
      joints:
        O2: {ground: [x0, y0]}
        O4: {ground: {from: O2, length: r1, angle_deg: theta0}}
        A: {crank: {pivot: O2, length: r2, phase_deg: theta0}}   # crank angle measured from the ground line
        B: {side: left, of: [A, O4]}                             # the coupler–rocker joint
        P: {link: [A, B], along: rcx, left: rcy}                   # the coupler point
      links:
        coupler: [A, B, r3]
        rocker: [O4, B, r4]
      driver: {joint: A, angles_deg: {start: 0, stop: 360, points: 73}}
    follow: P
    targets: targets/curve18.csv
    grashof: [O2, A, B, O4]   # the crank turns fully: Grashof crank-rocker (through the penalty)
parameters:                   # the literature's bounds
  r1: {lower: 0.0, upper: 60.0}
  r2: {lower: 0.0, upper: 60.0}
  r3: {lower: 0.0, upper: 60.0}
  r4: {lower: 0.0, upper: 60.0}
  rcx: {lower: -60.0, upper: 60.0}
  rcy: {lower: -60.0, upper: 60.0}
  theta0: {lower: 0.0, upper: 360.0, unit: deg}
  x0: {lower: -60.0, upper: 60.0}
  y0: {lower: -60.0, upper: 60.0}
penalty:
  G: {r1: 4.0, r2: 1.0, r3: 3.5, r4: 3.0, rcx: 1.0, rcy: 1.0, theta0: 0.0, x0: 0.0, y0: 0.0}   # a crank-rocker
  slope: {path_error: 100.0, transmission: 100.0}   # unit² and degrees per bound range past the border
  iter_max: 20
  distance: scaled
hypervolume_reference: {path_error: 1.0, transmission: 90.0}   # worse than G (0.67, 35.7°) in neither
optimizer:
  name: nsga2
  pop_size: 60
  max_evaluations: 6000
seed: 1
output: results
