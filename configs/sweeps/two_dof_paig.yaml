# PAIG on the cartpole and acrobot at the budget of two_dof_ablations.yaml
# (3 seeds, 10 epochs, one thread a trial), kept apart so that sweep's
# trial numbers stay as its records and notes name them. PAIG's U-Net and
# its 64x64 masked-image heads make a step far dearer than a caVAE's; with
# the fused convolutions and sparse heads (model.conv: fused,
# model.paig_head: sparse, the defaults) a one-thread step on a 2-core AMD
# EPYC took about 17 s for a cartpole batch of 1024 (640 steps a trial),
# beside the other trial, and an acrobot batch of 256 (2560 steps) about a
# quarter of that, so about 3-3.5 hours a trial and 10 for the six, two at
# a time
# (results/two_dof_ablations.md). A trial is checkpointed every 10 minutes
# (train.checkpoint_minutes), inside epochs too, so the sweep can be stopped
# and rerun losing at most that, on the same machine (a checkpoint with
# Adam's state is 94 MB, not one for git); finished trials are not rerun.
# Keep the run folders outside the work tree and resume with the same
# command:
#   lagvae generate --system cartpole --out data/cartpole
#   lagvae generate --system acrobot --out data/acrobot
#   LAGVAE_MALLOC=one-arena lagvae sweep configs/sweeps/two_dof_paig.yaml \
#       --jobs 2 --records results/sweeps/two_dof_paig --out /work/runs/two_dof_paig
systems: [cartpole, acrobot]
variants: [paig]
grid:
  train.seed: [0, 1, 2]
set:
  - train.epochs=10
  - train.threads=1
