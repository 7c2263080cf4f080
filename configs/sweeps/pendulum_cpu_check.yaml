# The pendulum models whose 20-epoch numbers moved between CPUs
# (results/pendulum_ablations.md): run on one machine as it is and again
# under scripts/with-l1d.sh with another CPU's L1 data cache, to see
# whether gemm's cache-sized blocking alone moves them. Each run about
# 2.5 min of training and 1 min of eval on one core.
#   lagvae sweep configs/sweeps/pendulum_cpu_check.yaml --rerun off --records results/sweeps/pendulum_cpu_check/xeon
# and pendulum_cpu_check_l1d32k.yaml (the same trials) under scripts/with-l1d.sh.
systems: [pendulum]
variants: [cavae, mlp_dynamics]
grid:
  train.seed: [0, 1, 2]
set:
  - train.epochs=20
  - train.threads=1
