# A cartpole model that predicts far (results/horizon.md, run D): VPT 20
# steps (27.5 on the rollouts whose cart stays in view, the pendulum
# model's), test MSE 3.702e-3 (3 % above the paper's 3.593e-3), control
# 92 % of the seed-0 starts and 86 % of the held-out seed-1 starts with the
# auto gains below. Made from pretrained/cartpole-plain-start in three stages: 4 epochs
# on 13-frame windows whose frames after step 4 weigh 0.1
# (train.late_frames), 1 epoch refitting the encoder and decoder to
# 5-frame windows under the frozen dynamics (train.freeze) at lr 1e-4, and
# the 2 epochs of this config at lr 3e-5; the checkpoint is the last
# stage's epoch 2. Its init_from names the second stage's run folder,
# which lives outside the repository: results/horizon.md has the commands.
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
  ignorable: []
  hgn_latent: 4
train:
  t_pred: 4
  integrator: rk4
  lr: 0.00003
  lr_steps: []
  adam_epsilon: 1e-8
  batch: 1024
  epochs: 2
  lambda: 0.01
  lambda_anneal: false
  homogeneous_controls: true
  seed: 0
  threads: 1
  init_from: /work/runs/cp_lf12_refit/checkpoints/epoch-1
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
  auto:                 # --gains auto for this model: pretrained/cartpole-plain-start's setting, not tuned again (results/horizon.md)
    omega: 6.0
    zeta: 1.0
    filter:
      alpha: 0.3
      beta: 0.1
      predict: learned
    note: "pretrained/cartpole-plain-start's control.auto, taken over untuned; 92 % on the seed-0 starts, 86 % on seed 1"
