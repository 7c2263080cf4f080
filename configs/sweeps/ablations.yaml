# The paper's ablation table (paper-facts section 5) with 3 seeds: every
# variant on every system with the variant configs' full schedules. Long:
# each cartpole/acrobot trial is many hours on 2 CPU cores.
#   lagvae sweep configs/sweeps/ablations.yaml --jobs 2
systems: [pendulum, cartpole, acrobot]
variants: [cavae, mlp_dynamics, caae, trad_encoder, trad_decoder, plain_vae, paig]
grid:
  train.seed: [0, 1, 2]
