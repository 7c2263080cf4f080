# PAIG on the pendulum at the budget of pendulum_ablations_vpt.yaml (3
# seeds, 20 epochs, one thread a trial), for the valid prediction time that
# the PAIG records of pendulum_ablations.yaml predate. Kept apart because a
# PAIG step costs about 60 caVAE steps (results/reproduce_full_estimate.md:
# about 1.6-2 hours a trial on one core of a 2-core AMD EPYC). Trials are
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
