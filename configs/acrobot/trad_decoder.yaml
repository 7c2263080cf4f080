# caEncoder + tradDecoder on the acrobot: the shared ablation, and one real
# exception. With no content images the elbow cannot be read off the drawn
# first link, so it is a freely learned point.
extends: [cavae.yaml, ../variants/trad_decoder.yaml]
model:
  elbow: learned_point
