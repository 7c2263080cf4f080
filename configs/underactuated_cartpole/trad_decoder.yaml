# caEncoder + tradDecoder on the underactuated cartpole: the cartpole's
# exception (configs/cartpole/trad_decoder.yaml). With no content images the
# pole's pivot cannot be read off the drawn cart, so it is the frame origin
# at the encoded cart position.
extends: [cavae.yaml, ../variants/trad_decoder.yaml]
model:
  pivot: frame_origin
