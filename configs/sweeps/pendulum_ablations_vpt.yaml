# The pendulum's budget ablation table again (20 epochs, 3 seeds, one
# thread a trial), every variant but PAIG, for the valid prediction time
# that the records of pendulum_ablations.yaml predate (results/pendulum_vpt.md);
# HGN's trials (added later) at the same budget.
#   lagvae sweep configs/sweeps/pendulum_ablations_vpt.yaml --jobs 2 \
#       --records results/sweeps/pendulum_ablations_vpt --out /work/runs/pendulum_vpt --rerun off
systems: [pendulum]
variants: [cavae, mlp_dynamics, caae, trad_encoder, trad_decoder, plain_vae, hgn]
grid:
  train.seed: [0, 1, 2]
set:
  - train.epochs=20
  - train.threads=1
