# Baseline "HGN" (Hamiltonian Generative Network, Toth et al., ICLR 2020):
# one MLP over the first two frames gives a Gaussian posterior of an abstract
# phase-space state (q, p), hgn_latent wide each; a learned Hamiltonian
# H(q, p, u) (tanh MLP, hidden width dynamics_hidden.mass) is integrated by
# leapfrog; a whole-image MLP decoder draws q. Scored like every variant: the
# same 5-frame windows from two frames, the same metric. Where it departs
# from HGN and why: docs/method.md.
# Composed onto a system's base config: configs/<system>/cavae.yaml.
model:
  latent: stochastic
  encoder: hgn
  dynamics: hamiltonian
  decoder: mlp
  hgn_latent: 4
train:
  integrator: leapfrog
eval:
  integrator: leapfrog
