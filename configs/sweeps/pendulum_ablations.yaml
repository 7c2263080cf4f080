# The pendulum column of the ablation table on a budget: every variant but
# PAIG, 3 seeds, 20 epochs each (the caVAE reaches the paper's MSE within
# 10). PAIG's U-Net costs about 8 s per batch of 512 on one CPU thread (about
# 9 minutes an epoch), so it is left to the full table (ablations.yaml).
#   lagvae sweep configs/sweeps/pendulum_ablations.yaml --jobs 1
systems: [pendulum]
variants: [cavae, mlp_dynamics, caae, trad_encoder, trad_decoder, plain_vae]
grid:
  train.seed: [0, 1, 2]
set:
  - train.epochs=20
  - train.threads=1
