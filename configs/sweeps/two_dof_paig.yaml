# PAIG on the cartpole and acrobot at the budget of two_dof_ablations.yaml
# (3 seeds, 10 epochs, one thread a trial), kept apart so that sweep's
# trial numbers stay as its records and notes name them. PAIG's U-Net and
# its 64x64 masked-image heads make a step far dearer than a caVAE's: on a
# 2026-12-18 Xeon core, 54-59 s for a cartpole batch of 1024 and 12 s for an
# acrobot batch of 256 (results/reproduce_full_estimate.md), so about 9.8
# and 8.5 hours a trial (about 25 on 2026-12-18's second, slower Xeon:
# 35 s an acrobot step). A trial is checkpointed every 10 minutes
# (train.checkpoint_minutes), inside epochs too, so the sweep can be stopped
# and rerun losing at most that, on the same machine (a checkpoint with
# Adam's state is 94 MB, not one for git); finished trials are not rerun.
# Only acrobot seed 0 has finished here: results/two_dof_ablations.md says
# why the other five are blocked. One malloc
# arena saves most of these steps' kernel time (README, the
# allocator paragraph; results/bench_malloc_{cartpole,acrobot}_paig.md):
#   LAGVAE_MALLOC=one-arena lagvae sweep configs/sweeps/two_dof_paig.yaml \
#       --jobs 2 --records results/sweeps/two_dof_paig
systems: [cartpole, acrobot]
variants: [paig]
grid:
  train.seed: [0, 1, 2]
set:
  - train.epochs=10
  - train.threads=1
