# The cartpole model that predicts farthest (results/horizon.md, "The flat
# track with the long windows"): VPT median 27.5 steps over all rollouts,
# 51.5 on those whose cart stays in view (the pendulum model: 27.5), 59
# under zero control; test MSE 3.848e-3 (the paper's 3.593e-3); control
# 88 % (seed 0) and 80 % (seed 1) with its own auto setting below (44 and
# 42 % with pretrained/cartpole-long's), short of the 90 % goal. Made from
# pretrained/cartpole-long with the flat track (model.ignorable: [r]): 1
# epoch on 13-frame windows whose frames after step 4 weigh 0.1, then this
# config's refit of the encoder and decoder under the frozen dynamics; the
# checkpoint is the refit's epoch 1. init_from names the first stage's
# run folder, outside the repository: results/horizon.md has the commands.
system: cartpole
data: data/cartpole
model:
  latent: stochastic
  encoder_hidden: 300
  content_hidden: 100
  dynamics_hidden:
    mass: 300
    potential: 100
    input: 100
  encoder: coordinate_aware
  decoder: coordinate_aware
  dynamics: lagrangian
  elbow: learned_point
  pivot: content_centre
  position_mean: linear
  unet:
  - 8
  - 16
  - 32
  paig_mask: blob
  conv: fused
  paig_head: sparse
  input_matrix: constant
  ignorable:
  - r
  hgn_latent: 4
train:
  t_pred: 4
  integrator: rk4
  lr: 0.0001
  lr_steps: []
  adam_epsilon: 1e-8
  batch: 1024
  epochs: 1
  lambda: 0.01
  lambda_anneal: false
  homogeneous_controls: true
  seed: 0
  threads: 1
  init_from: /work/runs/cp_long_flat13/checkpoints/epoch-1
  checkpoint_minutes: 10.0
  keep_every: 1
  late_frames: null
  freeze:
  - dynamics
  device: cpu
eval:
  integrator: rk4
  horizon:
    steps: 60
    trajectories: 32
control:
  start:
  - 0.9
  - 3.14
  - 0.0
  - 0.0
  goal:
  - 0.0
  - 0.0
  kp:
  - 5.0
  - 29.0
  kd:
  - 1.0
  - 9.0
  steps: 100
  auto:                 # --gains auto for this model, chosen on the seed-0 starts (results/horizon.md)
    omega: 4.0
    zeta: 1.0
    note: "chosen with lagvae control RUN --starts 50 --seed 0 --steps 100 --gains auto --omega W --zeta Z [--filter 0.3,0.1 --filter-predict learned] over (W, Z) in {(3, 1), (3.5, 1), (4, 0.7), (4, 0.85), (4, 1), (4, 1.2), (4.5, 1), (5, 0.7), (6, 1), (7, 1)}: (4, 1) without the filter, 88 %; (4.5, 1) gives 0 %, so the margin is narrow; reported on seed 1 (80 %)"
