# PAIG on the cartpole and acrobot at the budget of two_dof_ablations.yaml
# (3 seeds, 10 epochs, one thread a trial), kept apart so that sweep's
# trial numbers stay as its records and notes name them. PAIG's U-Net and
# its 64x64 masked-image heads make a step far dearer than a caVAE's: about
# 50-70 s of one core for a cartpole batch of 1024 and about 14 s for an
# acrobot batch of 256 (results/reproduce_full_estimate.md), so about 9-12
# hours a trial on a free core. Every epoch is checkpointed, so the sweep
# can be stopped and rerun; finished trials are not rerun.
#   lagvae sweep configs/sweeps/two_dof_paig.yaml --jobs 2 \
#       --records results/sweeps/two_dof_paig
systems: [cartpole, acrobot]
variants: [paig]
grid:
  train.seed: [0, 1, 2]
set:
  - train.epochs=10
  - train.threads=1
