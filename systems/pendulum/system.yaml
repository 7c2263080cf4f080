# The paper's pendulum: a uniform rod on a pivot, one torque (docs/paper.md).
# Every key: docs/systems.md.
model: model.xml
coordinates:
  - {name: phi, kind: angle}
controls:
  names: [torque]
  limit: 30.0              # |u| <= limit, the MJCF's ctrlrange
  data_set: [[0.0], [-1.0], [1.0], [-2.0], [2.0]]
image:
  channels: 1
  height: 32
  width: 32
  view_m: 4.4
  # The reference's pendulum frames are grey-level (anti-aliased), and a
  # rotated content image can match those; hard 1.45 px edges it cannot.
  supersample: 4
objects:
  - {geom: rod, group: 1, channel: 0, coordinate: 0, anchor: centre}
initial_state:             # independent uniform ranges of [q, qdot]
  - [-3.141592653589793, 3.141592653589793]
  - [-0.5, 0.5]
reject_beyond: [null, null]
task:                      # the paper's swing-up and gains
  start: [3.14, 0.0]
  goal: [0.0]
  kp: [6.0]
  kd: [1.0]
