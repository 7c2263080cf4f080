# Baseline "PAIG" (Physics-as-Inverse-Graphics, Jaques et al. 2020): a U-Net
# gives a soft mask per object, an MLP of each masked image gives that
# object's Cartesian (x, y); the decoder only translates learned contents and
# masks over a learned background, so it cannot draw rotation. Deterministic
# latents, Lagrangian dynamics on the 2K Cartesian coordinates.
# Composed onto a system's base config: configs/<system>/cavae.yaml.
model:
  latent: deterministic
  encoder: paig
  decoder: paig
  unet: [8, 16, 32]
  paig_mask: blob   # blob (each object mask starts as a small disc) | uniform (about 0.5 over the frame)
