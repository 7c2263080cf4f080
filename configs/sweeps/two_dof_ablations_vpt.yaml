# The other variants of two_dof_ablations.yaml again (the caVAE is in
# two_dof_cavae_vpt.yaml, HGN's records have it already), at the same 10-epoch
# budget and resolved configs, for what their records predate: the valid
# prediction time and the per-pixel MSE at steps 10, 30 and 60 (eval's
# horizon). Seed 0 first: a trial takes 12-35 min of training on one core
# plus 4-5 min of evaluation, so every variant gets one seed before any gets
# three; the grid is now [0, 1, 2] (finished trials are kept: seed 0 is done).
#   lagvae sweep configs/sweeps/two_dof_ablations_vpt.yaml --jobs 2 \
#       --records results/sweeps/two_dof_ablations_vpt --out /work/runs/two_dof_ablations_vpt
systems: [cartpole, acrobot]
variants: [mlp_dynamics, caae, trad_encoder, trad_decoder, plain_vae]
grid:
  train.seed: [0, 1, 2]
set:
  - train.epochs=10
  - train.threads=1
