# The supplementary's section S5 / Figure 7 on the pendulum: the caVAE with
# homogeneous-control batches (every batch one control value, the configs'
# default) against standard batches (windows of every control mixed), 3
# seeds, 20 epochs each as in pendulum_ablations.yaml. About 2.5 min a
# trial on one core.
#   lagvae sweep configs/sweeps/pendulum_batches.yaml --jobs 2 --figures
systems: [pendulum]
variants: [cavae]
grid:
  train.homogeneous_controls: [true, false]
  train.seed: [0, 1, 2]
set:
  - train.epochs=20
  - train.threads=1
