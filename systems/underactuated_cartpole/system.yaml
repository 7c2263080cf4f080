# Example system: the classic cartpole, pushed at the cart only (model.xml):
# two coordinates, one control. Its learned g(q) is a 2 x 1 matrix; the
# energy-based controller needs one control per coordinate, so `lagvae
# control` refuses it (docs/systems.md). Every key: docs/systems.md.
model: model.xml
coordinates:
  - {name: r, kind: position}
  - {name: phi, kind: angle}
controls:
  names: [cart_force]
  limit: 30.0
  data_set: [[0.0], [1.0], [-1.0], [2.0], [-2.0]]
image: {channels: 2, height: 64, width: 64, view_m: 4.8, supersample: 1}
objects:
  - {geom: cart, group: 1, channel: 0, coordinate: 0, anchor: centre}
  - {geom: pole, group: 2, channel: 1, coordinate: 1, anchor: {track: 0}}
initial_state:
  - [-2.2, 2.2]
  - [-3.14, 3.14]
  - [-0.1, 0.1]
  - [-0.2, 0.2]
# Keep a trajectory only while the cart's centre stays in view.
reject_beyond: [2.399, null, null, null]
task:                        # what a swing-up would be (not run: see above)
  start: [0.9, 3.14, 0.0, 0.0]
  goal: [0.0, 0.0]
  kp: [5.0, 29.0]
  kd: [1.0, 9.0]
