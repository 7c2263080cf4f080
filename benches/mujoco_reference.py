#!/usr/bin/env python3
"""Baseline for `scripts/bench.sh generate`: the same simulate-and-render loop
as `lagvae generate`, written plainly with the official `mujoco` Python
package (3.17.0, MUJOCO_GL=egl), single process.

For each initial condition: simulate 20 frames (10 RK4 substeps each) under
every constant control, apply the rejection rule, then render every frame of
the accepted ones, one pass per object (its geom group) into its own channel.
Prints one JSON line with the frames rendered and frames/s.
"""
import argparse
import json
import os
import time

os.environ.setdefault("MUJOCO_GL", "egl")
import mujoco  # noqa: E402
import numpy as np  # noqa: E402

SYSTEMS = {
    # initial ranges, rejection bounds |x_i| < b_i, controls, objects (group, channel), image (C, H, W)
    "pendulum": dict(
        ranges=[(-np.pi, np.pi), (-0.5, 0.5)],
        bounds=[None, None],
        controls=[[0.0], [-1.0], [1.0], [-2.0], [2.0]],
        objects=[(1, 0)],
        image=(1, 32, 32),
    ),
    "cartpole": dict(
        ranges=[(-2.2, 2.2), (-3.14, 3.14), (-0.1, 0.1), (-0.2, 0.2)],
        bounds=[2.399, None, None, None],
        controls=[[0, 0], [0, 1], [0, -1], [0, 2], [0, -2], [1, 0], [-1, 0], [2, 0], [-2, 0]],
        objects=[(1, 0), (2, 1)],
        image=(3, 64, 64),
    ),
    "acrobot": dict(
        ranges=[(-3.14, 3.14)] * 4,
        bounds=[None, None, 4 * np.pi, 9 * np.pi],
        controls=[[0, 0], [0, 1], [0, -1], [0, 2], [0, -2], [1, 0], [-1, 0], [2, 0], [-2, 0]],
        objects=[(1, 0), (2, 1)],
        image=(3, 64, 64),
    ),
}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--system", default="cartpole", choices=SYSTEMS)
    ap.add_argument("--models", default=os.path.join(os.path.dirname(__file__), "..", "models"))
    ap.add_argument("--trajectories", type=int, default=512)
    ap.add_argument("--steps", type=int, default=20)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    cfg = SYSTEMS[args.system]

    start = time.perf_counter()
    model = mujoco.MjModel.from_xml_path(os.path.join(args.models, f"{args.system}.xml"))
    data = mujoco.MjData(model)
    substeps = round(0.05 / model.opt.timestep)
    c, h, w = cfg["image"]
    renderer = mujoco.Renderer(model, height=h, width=w)
    options = []
    for group, _ in cfg["objects"]:
        opt = mujoco.MjvOption()
        opt.geomgroup[:] = 0
        opt.geomgroup[group] = 1
        options.append(opt)
    nq = model.nq
    rng = np.random.default_rng(args.seed)
    lo = np.array([r[0] for r in cfg["ranges"]])
    hi = np.array([r[1] for r in cfg["ranges"]])

    accepted = []  # [n][u] -> states [T, S]
    while len(accepted) < args.trajectories:
        s0 = rng.uniform(lo, hi)
        per_u = []
        ok = True
        for u in cfg["controls"]:
            mujoco.mj_resetData(model, data)
            data.qpos[:] = s0[:nq]
            data.qvel[:] = s0[nq:]
            data.ctrl[:] = u
            traj = np.empty((args.steps, 2 * nq))
            for t in range(args.steps):
                if t > 0:
                    for _ in range(substeps):
                        mujoco.mj_step(model, data)
                traj[t, :nq] = data.qpos
                traj[t, nq:] = data.qvel
                # Stop at the first frame that breaks a rule, as lagvae does.
                if any(b is not None and abs(traj[t, i]) >= b for i, b in enumerate(cfg["bounds"])):
                    ok = False
                    break
            if not ok:
                break
            per_u.append(traj)
        if ok:
            accepted.append(per_u)

    n_u = len(cfg["controls"])
    images = np.zeros((n_u, args.trajectories, args.steps, c, h, w), dtype=np.uint8)
    for n, per_u in enumerate(accepted):
        for ui, traj in enumerate(per_u):
            for t in range(args.steps):
                data.qpos[:] = traj[t, :nq]
                data.qvel[:] = traj[t, nq:]
                mujoco.mj_forward(model, data)
                for opt, (_, ch) in zip(options, cfg["objects"]):
                    renderer.update_scene(data, camera="front", scene_option=opt)
                    images[ui, n, t, ch] = renderer.render()[:, :, min(ch, 2)]
    secs = time.perf_counter() - start
    frames = n_u * args.trajectories * args.steps
    print(json.dumps({
        "system": args.system,
        "frames": frames,
        "seconds": round(secs, 3),
        "frames_per_s": round(frames / secs, 1),
        "mujoco": mujoco.__version__,
        "lit_fraction": float((images > 0).mean()),
    }))


if __name__ == "__main__":
    main()
