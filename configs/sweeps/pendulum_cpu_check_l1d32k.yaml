# pendulum_cpu_check.yaml's trials, to run under another CPU's L1 data
# cache (an AMD EPYC's: 32 KiB, 8-way); a file of its own so that its run
# folders are its own (results/pendulum_ablations.md):
#   scripts/with-l1d.sh 32K 8 -- lagvae sweep configs/sweeps/pendulum_cpu_check_l1d32k.yaml --rerun off --records results/sweeps/pendulum_cpu_check/xeon_l1d32k
systems: [pendulum]
variants: [cavae, mlp_dynamics]
grid:
  train.seed: [0, 1, 2]
set:
  - train.epochs=20
  - train.threads=1
