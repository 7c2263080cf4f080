system: cartpole
data: data/cartpole
model:
  variant: cavae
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
train:
  t_pred: 4
  integrator: rk4
  lr: 0.0001
  lr_steps:
  - - 11
    - 0.00003
  adam_epsilon: 1e-8
  batch: 1024
  epochs: 60
  lambda: 0.01
  lambda_anneal: false
  homogeneous_controls: true
  seed: 0
  threads: 2
  init_from: pretrained/cartpole-euler/checkpoints/best
eval:
  integrator: rk4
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
