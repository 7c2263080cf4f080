# Every variant on every system for a few steps: checks that the whole grid
# runs end to end (not a result). Tiny data sets: generate them first with
#   for s in pendulum cartpole acrobot; do
#     lagvae generate --system $s --trajectories 8 --out data/smoke-$s; done
systems: [pendulum, cartpole, acrobot]
variants: [cavae, caae, trad_encoder, trad_decoder, mlp_dynamics, plain_vae, paig, hgn]
grid:
  train.seed: [0]
set:
  - data=data/smoke-{system}
  - train.epochs=1
  - train.batch=16
