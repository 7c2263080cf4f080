# Lagrangian caVAE on the example underactuated cartpole
# (systems/underactuated_cartpole): the cartpole's model and schedule, with
# a 2 x 1 learned g(q) for its one control. `lagvae control` refuses it (one
# control for two coordinates); generate, train, eval and predict run.
# Data: lagvae generate --system underactuated_cartpole --out data/underactuated_cartpole
extends: ../cartpole/cavae.yaml
system: underactuated_cartpole
data: data/underactuated_cartpole
control:                  # the task of its system.yaml, for the record
  start: [0.9, 3.14, 0.0, 0.0]
  goal: [0.0, 0.0]
  kp: [5.0, 29.0]
  kd: [1.0, 9.0]
  steps: 100
