# The paper's fully actuated acrobot: two links, torques at both joints
# (docs/paper.md). Every key: docs/systems.md.
model: model.xml
coordinates:
  - {name: phi1, kind: angle}
  - {name: phi2, kind: angle}
controls:
  names: [shoulder_torque, elbow_torque]
  limit: 30.0
  data_set:
    - [0.0, 0.0]
    - [0.0, 1.0]
    - [0.0, -1.0]
    - [0.0, 2.0]
    - [0.0, -2.0]
    - [1.0, 0.0]
    - [-1.0, 0.0]
    - [2.0, 0.0]
    - [-2.0, 0.0]
image: {channels: 3, height: 64, width: 64, view_m: 4.4, supersample: 1}
objects:
  - {geom: link1, group: 1, channel: 0, coordinate: 0, anchor: centre}
  # The second link hangs from the end of the first; its angle is absolute.
  - {geom: link2, group: 2, channel: 1, coordinate: 1, anchor: {link_end: 0}}
initial_state:
  - [-3.14, 3.14]
  - [-3.14, 3.14]
  - [-3.14, 3.14]
  - [-3.14, 3.14]
reject_beyond: [null, null, 12.566370614359172, 28.274333882308138]  # 4 pi, 9 pi
task:
  start: [0.0, 0.0, 0.0, 0.0]
  goal: [3.14, 0.0]
  kp: [35.0, 20.0]
  kd: [25.0, 1.05]
