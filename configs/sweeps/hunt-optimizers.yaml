# The three optimisers on the Hunt platform, three seeds each, on a coarser workspace
# (3×3×3 positions × 9 orientations) so the whole sweep takes a few minutes.
# `penalopt compare results/sweeps/hunt-optimizers` then tabulates it, grouped by optimiser.
name: hunt-optimizers
base: ../hunt.yaml
output: results/sweeps
executor: local          # or: dask (with scheduler: tcp://host:8786, or none for a LocalCluster)
workers: 2
set:
  mechanism.options.grid: 3
axes:
  optimizer:
    - {name: simplex, max_evaluations: 4000, restarts: 3}
    - {name: ga, max_generations: 60, stall_generations: 30}
    - {name: es, max_generations: 60, stall_generations: 30}
  seed: [1, 2, 3]
