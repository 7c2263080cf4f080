# Example system: a fully actuated double pendulum of two unequal rods
# (model.xml). The worked example of docs/systems.md; every key is described
# there. Train it with configs/double_pendulum/cavae.yaml.
model: model.xml
coordinates:
  - {name: phi1, kind: angle}
  - {name: phi2, kind: angle}
controls:
  names: [shoulder_torque, elbow_torque]
  limit: 20.0                # the actuators' ctrlrange
  # Zero, and +-1, +-2 N m on one hinge at a time.
  data_set:
    - [0.0, 0.0]
    - [1.0, 0.0]
    - [-1.0, 0.0]
    - [2.0, 0.0]
    - [-2.0, 0.0]
    - [0.0, 1.0]
    - [0.0, -1.0]
    - [0.0, 2.0]
    - [0.0, -2.0]
image: {channels: 2, height: 64, width: 64, view_m: 4.0, supersample: 1}
objects:
  - {geom: upper, group: 1, channel: 0, coordinate: 0, anchor: centre}
  # The lower rod hangs from the end of the upper one; its angle is absolute.
  - {geom: lower, group: 2, channel: 1, coordinate: 1, anchor: {link_end: 0}}
initial_state:
  - [-3.14, 3.14]
  - [-3.14, 3.14]
  - [-2.0, 2.0]
  - [-2.0, 2.0]
# Drop a trajectory once a rod spins faster than 2 (upper) or 4 (lower)
# turns a second.
reject_beyond: [null, null, 12.566370614359172, 25.132741228718345]
task:                        # swing up from hanging to upright
  start: [0.0, 0.0, 0.0, 0.0]
  goal: [3.14, 0.0]
  # Swing the true system up on true states (tests/control.rs); a learned
  # model carries its own energy scale, which divides them: `--gains auto`.
  kp: [15.0, 2.0]
  kd: [6.0, 0.6]
