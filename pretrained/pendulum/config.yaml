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
control:
  start: [3.14, 0.0]
  goal: [0.0]
  kp: [6.0]
  kd: [1.0]
  steps: 100
  tuned:                    # lagvae control pretrained/pendulum --gains tuned
    kp: [11.2]
    kd: [1.86]
    note: "the paper's gains (Kp 6, Kd 1) times 1.86, the scale of this model's learned V against the true potential (the affine fit of lagvae reproduce's potential.png): M, V and g are learned up to one common factor, which divides the gains. Not tuned on starts. See results/control.md."
