#!/usr/bin/env python3
"""Baseline for `scripts/bench.sh train-step`: one training step (forward,
backward, Adam) of the pendulum Lagrangian caVAE in PyTorch eager on CPU,
written the way the reference implementation computes it: per-sample content
images, von Mises samples by Wood's rejection sampler, dV/dq and dM/dq by
double backward through torch.autograd.grad(create_graph=True), Euler steps,
affine_grid + grid_sample. Same shapes and thread count as
`lagvae bench train-step`. Prints one JSON object.
"""
import argparse
import json
import statistics
import time

import torch
import torch.nn.functional as F


def mlp(sizes, act):
    layers = []
    for i in range(len(sizes) - 1):
        layers.append(torch.nn.Linear(sizes[i], sizes[i + 1]))
        if i < len(sizes) - 2:
            layers.append(act())
    return torch.nn.Sequential(*layers)


class PSD(torch.nn.Module):
    """M = h^2 + 0.1 with h from three tanh layers (1 DOF)."""

    def __init__(self, d_in, hidden):
        super().__init__()
        self.net = torch.nn.Sequential(
            torch.nn.Linear(d_in, hidden), torch.nn.Tanh(),
            torch.nn.Linear(hidden, hidden), torch.nn.Tanh(),
            torch.nn.Linear(hidden, 1), torch.nn.Tanh())

    def forward(self, x):
        h = self.net(x)
        return h * h + 0.1


def von_mises_rsample(mean, kappa):
    """Wood's algorithm on S^1, vectorised; reparameterised through w(kappa)."""
    b = 1.0 / (2 * kappa + torch.sqrt(4 * kappa ** 2 + 1))
    x0 = (1 - b) / (1 + b)
    c = kappa * x0 + torch.log(1 - x0 ** 2)
    eps = torch.empty_like(kappa)
    done = torch.zeros_like(kappa, dtype=torch.bool)
    with torch.no_grad():
        while not bool(done.all()):
            e = torch.sin(torch.rand_like(kappa) * torch.pi / 2) ** 2
            w = (1 - (1 + b) * e) / (1 - (1 - b) * e)
            u = torch.rand_like(kappa)
            acc = (kappa * w + torch.log(1 - x0 * w) - c >= torch.log(u)) & ~done
            eps = torch.where(acc, e, eps)
            done = done | acc
    w = (1 - (1 + b) * eps) / (1 - (1 - b) * eps)
    sign = torch.where(torch.rand_like(kappa) < 0.5, -1.0, 1.0)
    s = sign * torch.sqrt(torch.clamp(1 - w ** 2, min=1e-12))
    cm, sm = mean[:, 0:1], mean[:, 1:2]
    return torch.cat([cm * w - sm * s, sm * w + cm * s], dim=1)


def kl_vm_uniform(kappa):
    ratio = torch.special.i1e(kappa) / torch.special.i0e(kappa)
    log_i0 = torch.log(torch.special.i0e(kappa)) + kappa
    return kappa * ratio - log_i0


class Model(torch.nn.Module):
    def __init__(self, side=32):
        super().__init__()
        self.side = side
        self.encoder = mlp([side * side, 300, 300, 3], torch.nn.ELU)
        self.content = mlp([1, 100, 100, side * side], torch.nn.ELU)
        self.V = mlp([2, 50, 50, 1], torch.nn.Tanh)
        self.g = mlp([2, 50, 50, 1], torch.nn.Tanh)
        self.M = PSD(2, 50)

    def encode(self, x):
        out = self.encoder(x)
        m = out[:, :2]
        return m, m / m.norm(dim=-1, keepdim=True), F.softplus(out[:, 2:3]) + 1

    def dynamics(self, z):
        cos, sin, qd, u = z.split([1, 1, 1, 1], dim=1)
        e = torch.cat([cos, sin], dim=1)
        M = self.M(e)
        V = self.V(e)
        dV = torch.autograd.grad(V.sum(), e, create_graph=True)[0]
        dVdq = dV[:, 0:1] * (-sin) + dV[:, 1:2] * cos
        dM = torch.autograd.grad(M.sum(), e, create_graph=True)[0]
        dMdq = dM[:, 0:1] * (-sin) + dM[:, 1:2] * cos
        qdd = (-0.5 * qd * qd * dMdq - dVdq + self.g(e) * u) / M
        return torch.cat([-sin * qd, cos * qd, qdd, torch.zeros_like(u)], dim=1)

    def loss(self, X, u, dt=0.05):
        T1, B, P = X.shape
        raw0, m0, k0 = self.encode(X[0])
        _, m1, _ = self.encode(X[1])
        q0 = von_mises_rsample(m0, k0)
        qd = (-(m1[:, 0:1] - m0[:, 0:1]) * m0[:, 1:2] + (m1[:, 1:2] - m0[:, 1:2]) * m0[:, 0:1]) / dt
        z = torch.cat([q0, qd, u], dim=1)
        zs = [z]
        for _ in range(T1 - 1):
            z = z + dt * self.dynamics(z)
            zs.append(z)
        zs = torch.stack(zs)
        cos = zs[..., 0].reshape(-1)
        sin = zs[..., 1].reshape(-1)
        n = cos.shape[0]
        theta = torch.zeros(n, 2, 3)
        theta[:, 0, 0] += cos
        theta[:, 0, 1] += -sin
        theta[:, 1, 0] += sin
        theta[:, 1, 1] += cos
        content = self.content(torch.ones(n, 1)).view(n, 1, self.side, self.side)
        grid = F.affine_grid(theta, (n, 1, self.side, self.side), align_corners=False)
        rec = F.grid_sample(content, grid, align_corners=False).view(T1, B, P)
        recon = ((rec - X) ** 2).sum([0, 2]).mean()
        kl = kl_vm_uniform(k0).mean()
        norm = (raw0.norm(dim=-1).mean() - 1) ** 2
        return recon + kl + 0.01 * norm


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--batch", type=int, default=512)
    ap.add_argument("--steps", type=int, default=30)
    ap.add_argument("--warmup", type=int, default=5)
    ap.add_argument("--threads", type=int, default=2)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    torch.manual_seed(0)
    model = Model()
    opt = torch.optim.Adam(model.parameters(), lr=1e-3)
    T1, B, P = 5, args.batch, 32 * 32
    X = (torch.rand(T1, B, P) < 0.05).float()
    u = torch.ones(B, 1)
    times = []
    for i in range(args.warmup + args.steps):
        t0 = time.perf_counter()
        opt.zero_grad()
        loss = model.loss(X, u)
        loss.backward()
        opt.step()
        if i >= args.warmup:
            times.append((time.perf_counter() - t0) * 1e3)
    print(json.dumps({
        "system": "pendulum", "batch": B, "threads": args.threads, "steps": args.steps,
        "median_ms": statistics.median(times), "min_ms": min(times), "max_ms": max(times),
        "torch": torch.__version__,
    }))


if __name__ == "__main__":
    main()
