# The supplementary's section S5 / Figure 7 on the cartpole: the caVAE with
# standard batches (windows of every control mixed) instead of the configs'
# homogeneous-control batches, 3 seeds, 10 epochs each: the budget of
# two_dof_ablations.yaml, whose `cavae` row is the same model with
# homogeneous batches (the same trials, so they are not run again here).
# About 20 min a trial on one core.
#   lagvae sweep configs/sweeps/cartpole_batches.yaml --jobs 2 --figures
systems: [cartpole]
variants: [cavae]
grid:
  train.homogeneous_controls: [false]
  train.seed: [0, 1, 2]
set:
  - train.epochs=10
  - train.threads=1
