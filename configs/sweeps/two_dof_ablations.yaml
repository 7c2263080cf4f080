# The cartpole and acrobot columns of the ablation table on a budget: every
# variant but PAIG, 3 seeds, 4 epochs each (36 steps of 1024 windows an epoch),
# on the full data sets (lagvae generate --system cartpole|acrobot). The
# full schedules (ablations.yaml) are 60+ epochs, about 100 minutes a trial
# on 2 CPU cores, so 36 trials would take days here; this budget compares
# the variants at one equal, early point of training. PAIG's U-Net is left
# to ablations.yaml (results/pendulum_ablations.md gives its cost).
#   lagvae sweep configs/sweeps/two_dof_ablations.yaml --jobs 2
systems: [cartpole, acrobot]
variants: [cavae, mlp_dynamics, caae, trad_encoder, trad_decoder, plain_vae]
grid:
  train.seed: [0, 1, 2]
set:
  - train.epochs=4
  - train.threads=1
