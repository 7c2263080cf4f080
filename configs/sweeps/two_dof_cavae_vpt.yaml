# The caVAE's two-DOF rows of two_dof_ablations.yaml again, at the same
# 10-epoch budget and with the same resolved configs, for what their records
# predate: the valid prediction time and the per-pixel MSE at steps 10, 30
# and 60 (eval's horizon), to set beside HGN's at an equal budget.
#   lagvae sweep configs/sweeps/two_dof_cavae_vpt.yaml --jobs 2 \
#       --records results/sweeps/two_dof_cavae_vpt --out /work/runs/two_dof_cavae_vpt
systems: [cartpole, acrobot]
variants: [cavae]
grid:
  train.seed: [0, 1, 2]
set:
  - train.epochs=10
  - train.threads=1
