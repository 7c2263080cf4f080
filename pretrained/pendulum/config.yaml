system: pendulum
data: data/pendulum
model:
  variant: cavae
  encoder_hidden: 300
  content_hidden: 100
  dynamics_hidden:
    mass: 50
    potential: 50
    input: 50
train:
  t_pred: 4
  integrator: euler
  lr: 0.001
  lr_steps:
  - - 120
    - 0.0003
  - - 200
    - 0.0001
  adam_epsilon: 1e-8
  batch: 512
  epochs: 300
  lambda: 0.01
  lambda_anneal: false
  homogeneous_controls: true
  seed: 0
  threads: 0
eval:
  integrator: rk4
