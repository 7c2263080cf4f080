# Ablation "caEncoder + tradDecoder": coordinate-aware encoders; a plain MLP
# decoder from the latent embedding to the whole image.
# Composed onto a system's base config: configs/<system>/cavae.yaml; the
# cartpole and the acrobot add one exception each (configs/<system>/trad_decoder.yaml).
model:
  decoder: mlp
