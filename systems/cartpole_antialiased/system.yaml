# Example system: the paper's cartpole (systems/cartpole) in anti-aliased
# frames. Each pixel is the share of it an object covers (drawn 4 x 4 times
# finer, box-filtered down), where the paper's frames are hard-edged: there
# the image, and so the encoding, stays the same while the cart moves by up
# to one pixel (0.075 m of track), which limits control from images
# (results/control.md). The physics, the data set's states and the task are
# the cartpole's.
model: model.xml
coordinates:
  - {name: r, kind: position}
  - {name: phi, kind: angle}
controls:
  names: [cart_force, hinge_input]
  limit: 30.0
  # The paper's 9 constant controls: 0, +-1, +-2 on one input at a time.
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
image: {channels: 3, height: 64, width: 64, view_m: 4.8, supersample: 4}
objects:
  - {geom: cart, group: 1, channel: 0, coordinate: 0, anchor: centre}
  - {geom: pole, group: 2, channel: 1, coordinate: 1, anchor: {track: 0}}
initial_state:
  - [-2.2, 2.2]
  - [-3.14, 3.14]          # the reference samples angles in +-3.14, not +-pi
  - [-0.1, 0.1]
  - [-0.2, 0.2]
# A trajectory is dropped once some frame has |state[i]| >= this: the
# reference keeps one only while the cart's centre stays in view.
reject_beyond: [2.399, null, null, null]
task:
  start: [0.9, 3.14, 0.0, 0.0]
  goal: [0.0, 0.0]
  kp: [5.0, 29.0]
  kd: [1.0, 9.0]
