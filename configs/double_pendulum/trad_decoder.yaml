# caEncoder + tradDecoder on the double pendulum: the acrobot's exception
# (configs/acrobot/trad_decoder.yaml). With no content images the elbow
# cannot be read off the drawn upper rod, so it is a freely learned point.
extends: [cavae.yaml, ../variants/trad_decoder.yaml]
model:
  elbow: learned_point
