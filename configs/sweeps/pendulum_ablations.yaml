# The pendulum column of the ablation table on a budget: every variant, 3
# seeds, 20 epochs each (the caVAE reaches the paper's MSE within 10).
# PAIG's U-Net dominates: about 6 s of CPU per batch of 512
# (`lagvae bench train-step --variant paig --threads 1`), so about 6.5 min
# an epoch and 2 hours a trial, against 2.5 min for the caVAE (2026-12-17:
# 5.4-5.9 s a batch once resumed with src/platform/malloc.rs at epoch 4, 136 min of
# training in all, 3 min of eval).
#   lagvae sweep configs/sweeps/pendulum_ablations.yaml --jobs 1
systems: [pendulum]
variants: [cavae, mlp_dynamics, caae, trad_encoder, trad_decoder, plain_vae, paig]
grid:
  train.seed: [0, 1, 2]
set:
  - train.epochs=20
  - train.threads=1
