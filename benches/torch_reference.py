#!/usr/bin/env python3
"""Baseline for `scripts/bench.sh train-step`: one training step (forward,
backward, Adam) of the Lagrangian caVAE (pendulum, cartpole or acrobot) in
PyTorch eager on CPU,
written the way the reference implementation computes it: per-sample content
images, von Mises samples by Wood's rejection sampler, dV/dq and dM/dq by
double backward through torch.autograd.grad(create_graph=True), Euler steps,
affine_grid + grid_sample, attention windows by grid_sample of each frame.
Same shapes, network sizes and thread count as `lagvae bench train-step`.
Prints one JSON object.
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


class PSD2(torch.nn.Module):
    """M = L L^T + 0.1 I with L lower triangular from three tanh layers (2 DOF)."""

    def __init__(self, d_in, hidden):
        super().__init__()
        self.net = mlp([d_in, hidden, hidden, 3], torch.nn.Tanh)

    def forward(self, x):
        l11, l21, l22 = self.net(x).split([1, 1, 1], dim=1)
        zero = torch.zeros_like(l11)
        L = torch.cat([l11, zero, l21, l22], dim=1).view(-1, 2, 2)
        return L @ L.transpose(1, 2) + 0.1 * torch.eye(2)


def theta_of(c, s, tx, ty):
    return torch.stack([torch.cat([c, -s, tx], 1), torch.cat([s, c, ty], 1)], 1)


def placing(c, s, x, y):
    """Content rotated by (c, s) and drawn at (x, y) (normalised units)."""
    return theta_of(c, s, -x * c + y * s, -x * s - y * c)


class Model2(torch.nn.Module):
    """Two objects, one per channel: cartpole (cart position, pole angle read
    through a window at the cart) or acrobot (two angles, link 2's window at
    the end of link 1)."""

    def __init__(self, system, side=64):
        super().__init__()
        self.system, self.side = system, side
        px = side * side
        first = 2 if system == "cartpole" else 3
        self.enc = torch.nn.ModuleList([mlp([px, 300, 300, first], torch.nn.ELU),
                                        mlp([px, 300, 300, 3], torch.nn.ELU)])
        self.content = torch.nn.ModuleList([mlp([1, 100, 100, px], torch.nn.ELU) for _ in range(2)])
        d = 3 if system == "cartpole" else 4
        self.V = mlp([d, 100, 100, 1], torch.nn.Tanh)
        self.g = mlp([d, 100, 100, 4], torch.nn.Tanh)
        self.M = PSD2(d, 300)
        self.link = torch.nn.Parameter(torch.zeros(1))

    def crop(self, img, x, y):
        n = img.shape[0]
        one, zero = torch.ones(n, 1), torch.zeros(n, 1)
        grid = F.affine_grid(theta_of(one, zero, x, y), (n, 1, self.side, self.side), align_corners=False)
        return F.grid_sample(img.view(n, 1, self.side, self.side), grid, align_corners=False).view(n, -1)

    def encode(self, x):
        hw = self.side ** 2
        n = x.shape[0]
        out0 = self.enc[0](x[:, :hw])
        if self.system == "cartpole":
            r = torch.tanh(out0[:, 0:1])
            var = torch.exp(out0[:, 1:2]) + 1e-4
            c1 = (out0[:, 0:1], r, var)
            ax, ay = r, torch.zeros(n, 1)
        else:
            raw = out0[:, :2]
            m = raw / raw.norm(dim=-1, keepdim=True)
            c1 = (raw, m, F.softplus(out0[:, 2:3]) + 1)
            l = torch.sigmoid(self.link)
            ax, ay = l * m[:, 1:2], l * m[:, 0:1]
        out1 = self.enc[1](self.crop(x[:, hw:2 * hw], ax, ay))
        raw = out1[:, :2]
        c2 = (raw, raw / raw.norm(dim=-1, keepdim=True), F.softplus(out1[:, 2:3]) + 1)
        return c1, c2

    def embed_parts(self, e):
        """(cos/sin or r) embedding -> dq basis per coordinate."""
        if self.system == "cartpole":
            r, c, s = e.split([1, 1, 1], 1)
            return [torch.cat([torch.ones_like(r), 0 * c, 0 * s], 1), torch.cat([0 * r, -s, c], 1)]
        c1, s1, c2, s2 = e.split([1, 1, 1, 1], 1)
        z = torch.zeros_like(c1)
        return [torch.cat([-s1, c1, z, z], 1), torch.cat([z, z, -s2, c2], 1)]

    def dynamics(self, e, qd, u):
        basis = self.embed_parts(e)
        M = self.M(e)
        V = self.V(e)
        dV = torch.autograd.grad(V.sum(), e, create_graph=True)[0]
        dVdq = torch.cat([(dV * b).sum(1, keepdim=True) for b in basis], 1)
        # dM/dq_j entry by entry, by double backward.
        dMde = [torch.autograd.grad(M[:, i, j].sum(), e, create_graph=True)[0]
                for (i, j) in [(0, 0), (0, 1), (1, 1)]]
        dMdq = []
        for b in basis:
            d00, d01, d11 = [(g * b).sum(1) for g in dMde]
            dMdq.append(torch.stack([torch.stack([d00, d01], 1), torch.stack([d01, d11], 1)], 1))
        Mdot = dMdq[0] * qd[:, 0:1, None] + dMdq[1] * qd[:, 1:2, None]
        quad = torch.cat([(qd[:, None, :] @ dm @ qd[:, :, None]).view(-1, 1) for dm in dMdq], 1)
        G = self.g(e).view(-1, 2, 2)
        rhs = (G @ u[:, :, None]).squeeze(2) - (Mdot @ qd[:, :, None]).squeeze(2) + 0.5 * quad - dVdq
        qdd = torch.linalg.solve(M, rhs)
        de = sum(b * qd[:, j:j + 1] for j, b in enumerate(basis))
        return de, qdd

    def loss(self, X, u, dt=0.05):
        T1, B, P = X.shape
        hw = self.side ** 2
        (a0, b0, k0), (raw0, m0, kap0) = self.encode(X[0])
        (a1, b1, k1), (_, m1, _) = self.encode(X[1])
        ang = lambda m0, m1: (-(m1[:, 0:1] - m0[:, 0:1]) * m0[:, 1:2] + (m1[:, 1:2] - m0[:, 1:2]) * m0[:, 0:1]) / dt
        q2 = von_mises_rsample(m0, kap0)
        if self.system == "cartpole":
            r0 = b0 + torch.sqrt(k0) * torch.randn_like(b0)
            e = torch.cat([r0, q2], 1)
            qd = torch.cat([(b1 - b0) / dt, ang(m0, m1)], 1)
            kl = 0.5 * (k0 + b0 ** 2 - 1 - torch.log(k0)).mean() + kl_vm_uniform(kap0).mean()
            norm = (raw0.norm(dim=-1).mean() - 1) ** 2
        else:
            q1 = von_mises_rsample(b0, k0)
            e = torch.cat([q1, q2], 1)
            qd = torch.cat([ang(b0, b1), ang(m0, m1)], 1)
            kl = kl_vm_uniform(k0).mean() + kl_vm_uniform(kap0).mean()
            norm = (a0.norm(dim=-1).mean() - 1) ** 2 + (raw0.norm(dim=-1).mean() - 1) ** 2
        es = [e]
        for _ in range(T1 - 1):
            de, qdd = self.dynamics(e, qd, u)
            e, qd = e + dt * de, qd + dt * qdd
            es.append(e)
        es = torch.cat(es, 0)
        n = es.shape[0]
        zero = torch.zeros(n, 1)
        if self.system == "cartpole":
            r, c, s = es.split([1, 1, 1], 1)
            thetas = [placing(torch.ones(n, 1), zero, r, zero), placing(c, s, r, zero)]
        else:
            c1, s1, c2, s2 = es.split([1, 1, 1, 1], 1)
            l = torch.sigmoid(self.link)
            thetas = [placing(c1, s1, zero, zero), placing(c2, s2, l * s1, l * c1)]
        recon = 0
        for k, theta in enumerate(thetas):
            content = self.content[k](torch.ones(n, 1)).view(n, 1, self.side, self.side)
            grid = F.affine_grid(theta, (n, 1, self.side, self.side), align_corners=False)
            rec = F.grid_sample(content, grid, align_corners=False).view(T1, B, hw)
            recon = recon + ((rec - X[:, :, k * hw:(k + 1) * hw]) ** 2).sum([0, 2]).mean()
        return recon + kl + 0.01 * norm


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--system", default="pendulum", choices=["pendulum", "cartpole", "acrobot"])
    ap.add_argument("--batch", type=int, default=512)
    ap.add_argument("--steps", type=int, default=30)
    ap.add_argument("--warmup", type=int, default=5)
    ap.add_argument("--threads", type=int, default=2)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    torch.manual_seed(0)
    if args.system == "pendulum":
        model, P, m = Model(), 32 * 32, 1
    else:
        model, P, m = Model2(args.system), 3 * 64 * 64, 2
    opt = torch.optim.Adam(model.parameters(), lr=1e-3)
    T1, B = 5, args.batch
    X = (torch.rand(T1, B, P) < 0.05).float()
    u = torch.ones(B, m)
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
        "system": args.system, "batch": B, "threads": args.threads, "steps": args.steps,
        "median_ms": statistics.median(times), "min_ms": min(times), "max_ms": max(times),
        "torch": torch.__version__,
    }))


if __name__ == "__main__":
    main()
