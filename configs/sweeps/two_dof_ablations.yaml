# The cartpole and acrobot columns of the ablation table on a budget: every
# variant but PAIG, 3 seeds, 10 epochs each (an epoch: 64 steps of 1024 windows
# on the cartpole, 256 of 256 on the acrobot), on the full data sets (lagvae generate --system cartpole|acrobot). The
# pretrained models took 73 (cartpole, 140 min) and 38 epochs (acrobot, 91
# min) on 2 CPU cores, so 36 such trials would take days here; this budget
# (20-60 min of training on one shared core for a caVAE-sized trial, depending
# on the machine, about twice that for the plain MLP decoders, then 2-7 min
# of evaluation; results/two_dof_ablations.md) compares the variants at one
# equal, early point of training. PAIG's U-Net is left
# to ablations.yaml (results/pendulum_ablations.md gives its cost).
#   lagvae sweep configs/sweeps/two_dof_ablations.yaml --jobs 2 --figures \
#       --records results/sweeps/two_dof_ablations
# (the records folder holds the trials finished so far; those are not rerun)
systems: [cartpole, acrobot]
variants: [cavae, mlp_dynamics, caae, trad_encoder, trad_decoder, plain_vae, hgn]
grid:
  train.seed: [0, 1, 2]
set:
  - train.epochs=10
  - train.threads=1
