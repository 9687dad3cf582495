# The largest stroke of an offset slider-crank at a least transmission angle of 40° over a full
# crank turn (72 crank angles), on the compiled engine (penalopt.engine; the check returns a margin):
#
#     penalopt run examples/slider_stroke/study-engine.yaml
#
# study.yaml is the same study on the numpy protocol (a boolean check).
name: slider-stroke-engine
description: offset slider-crank, largest stroke with the transmission angle ≥ 40° over a full turn (compiled engine)
mechanism:
  file: slider_stroke.py
  name: SliderStrokeEngine
  objective: stroke
  options:
    min_transmission_deg: 40.0
    angles: 72
parameters:
  r: {lower: 10.0, upper: 60.0, unit: mm}
  l: {lower: 40.0, upper: 250.0, unit: mm}
  e: {lower: -40.0, upper: 40.0, unit: mm}
penalty:
  G: {r: 30.0, l: 150.0, e: 10.0}    # (r + |e|) / l = 0.27 ≤ cos 40°: assembles, μ ≥ 74° everywhere
  slope: 100.0
  eps:
    det: 1.0                         # mm, |det J_v| = l·|cos φ|
  iter_max: 20
  bisection_tol: 1.0e-6
optimizer:
  name: cma
  sigma0: 0.1
  max_evaluations: 2016
seed: 1
output: results
