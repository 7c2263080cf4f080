# The paper's ablation table (docs/paper.md) with 3 seeds: every
# variant on every system with the variant configs' full schedules. Long:
# 11-90 hours a cartpole/acrobot trial on one CPU core, 490-1000 for PAIG;
# about 110-127 days in all on 2 cores (results/reproduce_full_estimate.md).
#   lagvae sweep configs/sweeps/ablations.yaml --jobs 2
systems: [pendulum, cartpole, acrobot]
variants: [cavae, mlp_dynamics, caae, trad_encoder, trad_decoder, plain_vae, paig, hgn]
grid:
  train.seed: [0, 1, 2]
