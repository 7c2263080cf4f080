# Lagrangian caVAE on the example double pendulum (systems/double_pendulum):
# the acrobot's model and schedule (two angles, the lower rod read through a
# window on the end of the upper one), on this system's data and task.
# Data: lagvae generate --system double_pendulum --out data/double_pendulum
extends: ../acrobot/cavae.yaml
system: double_pendulum
data: data/double_pendulum
control:                  # the task of systems/double_pendulum/system.yaml
  start: [0.0, 0.0, 0.0, 0.0]   # hanging down
  goal: [3.14, 0.0]             # upright
  kp: [15.0, 2.0]
  kd: [6.0, 0.6]
  steps: 100
