# The cartpole's Lagrangian caVAE on anti-aliased frames
# (systems/cartpole_antialiased): the recipe of pretrained/cartpole, one
# epoch of RK4 rollouts with the flat track and the corrected starting
# velocity from pretrained/cartpole-plain-start (trained on the paper's
# hard-edged frames), here on the anti-aliased ones (results/control.md).
# Data: lagvae generate --system cartpole_antialiased --out data/cartpole_antialiased
extends: ../cartpole/cavae.yaml
system: cartpole_antialiased
data: data/cartpole_antialiased
model:
  input_matrix: constant
  ignorable: [r]
  start_velocity: corrected
train:
  integrator: rk4
  lr: 1.0e-4
  lr_steps: []
  epochs: 1
  init_from: pretrained/cartpole-plain-start/checkpoints/best
