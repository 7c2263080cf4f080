# PAIG on the pendulum at the budget of pendulum_ablations_vpt.yaml (3
# seeds, 20 epochs, one thread a trial), for the valid prediction time that
# the PAIG records of pendulum_ablations.yaml predate. Kept apart because a
# PAIG step costs many caVAE steps: 1.27 s a step on one thread, two trials
# at once on a 2-core AMD EPYC (L1d 48K, AVX-512), so about 27 minutes of
# training a trial (1280 steps; measured 2026-12-24). Trials are
# checkpointed every 10 minutes (train.checkpoint_minutes) and resume with
# the same command on the same machine; finished ones are kept by their
# records:
#   lagvae generate --system pendulum --out data/pendulum
#   LAGVAE_MALLOC=one-arena lagvae sweep configs/sweeps/pendulum_paig_vpt.yaml \
#       --jobs 2 --records results/sweeps/pendulum_paig_vpt --out /work/runs/pendulum_paig_vpt --rerun off
systems: [pendulum]
variants: [paig]
grid:
  train.seed: [0, 1, 2]
set:
  - train.epochs=20
  - train.threads=1
