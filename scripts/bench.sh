#!/usr/bin/env bash
# Benchmarks that compare lagvae against a baseline measured in the same run.
#
#   scripts/bench.sh generate [SYSTEM]
#     Times `lagvae generate` on the default SYSTEM data set (cartpole unless
#     given; 512 initial conditions x 9 controls x 20 frames) with all cores and
#     with one worker, and benches/mujoco_reference.py (official `mujoco`
#     Python package 3.17.0, MUJOCO_GL=egl, one process) doing the same
#     simulate-and-render loop on the same MJCF; prints frames/s and ratios,
#     then times all three default data sets back to back. Writes
#     results/bench_generate.json and results/bench_generate.md.
#
#   scripts/bench.sh train-step [SYSTEM|all] [STEPS]
#     Times the full training step (forward, backward, Adam) of the caVAE with
#     `lagvae bench train-step` and, in the same run, benches/torch_reference.py
#     (PyTorch eager on CPU, the reference algorithm with double backward),
#     both at batch 512 with all cores, median of STEPS (30) steps; prints both
#     and the ratio and writes results/bench_train_step_SYSTEM.{json,md}.
#
#   scripts/bench.sh conv [SYSTEM] [BATCH]
#     Times every convolution of SYSTEM's (acrobot unless given) PAIG U-Net on
#     the two frames of BATCH (256) windows with `lagvae bench conv`: forward,
#     input gradient and weight gradient, our fused kernels and burn-flex's
#     conv2d under burn's autodiff, in the same run, with the f32 matmul peak;
#     writes results/bench_conv.{json,md}.
#
#   scripts/bench.sh paig [SYSTEM] [BATCH] [STEPS] [ROUNDS]
#     Times the PAIG training step (acrobot, batch 256, 2 steps unless given)
#     on all cores with our kernels and with burn's own ops
#     (--set model.conv=burn --set model.paig_head=dense), alternating ROUNDS
#     (2) times in the same run; prints each side's FLOPs, GFLOP/s and
#     fraction of the matmul peak and the speed-up; writes
#     results/bench_train_step_SYSTEM_paig.{json,md}. With BASELINE=BIN and
#     BASELINE_CWD=DIR it also times an older lagvae binary (e.g. one built
#     from a `git worktree` of an earlier commit, run in that checkout) as a
#     third side, labelled BASELINE_LABEL.
#
#   scripts/bench.sh malloc [SYSTEM] [VARIANT] [THREADS] [STEPS] [ROUNDS] [BATCH]
#     Times `lagvae bench train-step` (pendulum paig, 1 thread, 3 steps, batch
#     512 unless given) with the allocator settings of src/platform/malloc.rs and,
#     alternating in the same run, with them and one arena for every thread
#     (LAGVAE_MALLOC=one-arena) and with glibc's defaults (LAGVAE_MALLOC=default),
#     ROUNDS (2) times each; prints the medians, the CPU and kernel time and
#     page faults of each process and the ratios, and writes
#     results/bench_malloc_SYSTEM_VARIANT.{json,md}.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"

what="${1:-}"
case "$what" in
  generate) system="${2:-cartpole}" ;;
  train-step) system="${2:-pendulum}"; steps="${3:-30}" ;;
  malloc|conv|paig) ;;
  *) echo "usage: scripts/bench.sh generate [SYSTEM] | train-step [SYSTEM|all] [STEPS] | conv [SYSTEM] [BATCH] | paig [SYSTEM] [BATCH] [STEPS] [ROUNDS] | malloc [SYSTEM] [VARIANT] [THREADS] [STEPS] [ROUNDS] [BATCH]" >&2; exit 2 ;;
esac

cargo build --release --locked --quiet
# Every result names the machine it was measured on the same way.
cores="$(nproc)"
BENCH_MACHINE="$cores cores, $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | sed 's/^[[:space:]]*//')"
export BENCH_MACHINE
bin="$root/target/release/lagvae"

if [ "$what" = conv ]; then
  system="${2:-acrobot}"; batch="${3:-256}"
  echo "[bench] lagvae bench conv --system $system --batch $batch --threads $cores"
  out=$("$bin" bench conv --system "$system" --batch "$batch" --threads "$cores" --json)
  python3 - "$out" "$cores" <<'PY'
import datetime, json, os, sys
r, cores = json.loads(sys.argv[1]), int(sys.argv[2])
command = f"scripts/bench.sh conv {r['system']} {r['batch']}"
res = {"command": command, "date": datetime.date.today().isoformat(), "machine": os.environ["BENCH_MACHINE"], **r}
with open("results/bench_conv.json", "w") as f:
    json.dump(res, f, indent=2); f.write("\n")
passes = ("forward", "input gradient", "weight gradient")
tot = {k: [0.0, 0.0, 0.0] for k in ("ours", "burn")}
rows = []
for l in r["layers"]:
    # The first layer reads data: training never takes its input gradient.
    for k in tot:
        for i in range(3):
            if not (l["layer"] == "down0.a" and i == 1):
                tot[k][i] += l[f"{k}_ms"][i]
    cells = " | ".join(f"{l['ours_gflops'][i]:.1f} / {l['burn_gflops'][i]:.1f}" for i in range(3))
    rows.append(f"| {l['layer']} | {l['shape']} | {2 * l['macs'] / 1e9:.2f} | {cells} |")
speed = [tot["burn"][i] / tot["ours"][i] for i in range(3)]
all_ours, all_burn = sum(tot["ours"]), sum(tot["burn"])
print(f"U-Net convolutions of a step: ours {all_ours:.0f} ms, burn's {all_burn:.0f} ms ({all_burn / all_ours:.2f}x)")
newline = "\n"
with open("results/bench_conv.md", "w") as f:
    f.write(f"""# Convolution benchmark: the PAIG U-Net on {r['system']}

Command: `{command}` ({res['date']}, {res['machine']}).

Every convolution of the {r['system']} PAIG U-Net (`configs/{r['system']}/paig.yaml`) on the two
encoded frames of {r['batch']} windows, {r['threads']} threads, median of {r['reps']} runs of each pass.
Ours: `src/model/kernels/conv.rs` (im2col tiles + `gemm`, bias and ReLU fused in the training
model; here without the ReLU). burn's: burn-flex's `conv2d` and burn's default backward
(input gradient by `conv_transpose2d`, weight gradient by a convolution with batch and channels
swapped). GFLOP/s count 2 per multiply-add; each pass does the forward's multiply-adds.
The f32 matmul peak of these threads, measured in the same run (1024^3 through `gemm`):
{r['peak_gflops']:.1f} GFLOP/s.

| layer | [n, c_in, c_out, h, w, k] | GFLOP a pass | forward GFLOP/s, ours / burn's | input gradient | weight gradient |
|---|---|---|---|---|---|
{newline.join(rows)}

Sum over the layers as a training step runs them (the first layer's input gradient is never
taken): forward {tot['ours'][0]:.0f} ms against {tot['burn'][0]:.0f} ms ({speed[0]:.2f}x), input gradient
{tot['ours'][1]:.0f} against {tot['burn'][1]:.0f} ms ({speed[1]:.2f}x), weight gradient {tot['ours'][2]:.0f} against
{tot['burn'][2]:.0f} ms ({speed[2]:.2f}x); all passes {all_ours:.0f} ms against {all_burn:.0f} ms ({all_burn / all_ours:.2f}x).
""")
PY
  exit 0
fi

if [ "$what" = paig ]; then
  python3 - "$bin" "${2:-acrobot}" "${3:-256}" "${4:-2}" "${5:-2}" "$cores" <<'PY'
import datetime, json, os, statistics, subprocess, sys
bin, system = sys.argv[1], sys.argv[2]
batch, steps, rounds, cores = (int(x) for x in sys.argv[3:7])
base = [bin, "bench", "train-step", "--system", system, "--variant", "paig", "--threads", str(cores),
        "--batch", str(batch), "--steps", str(steps), "--warmup", "1", "--json"]
sides = {
    "ours": ([], "our kernels (`model.conv: fused`, `model.paig_head: sparse`, the defaults)"),
    "burn": (["--set", "model.conv=burn", "--set", "model.paig_head=dense"],
             "burn's ops (`--set model.conv=burn --set model.paig_head=dense`)"),
}
baseline = os.environ.get("BASELINE")
if baseline:
    sides["baseline"] = ([], os.environ.get("BASELINE_LABEL", baseline))
runs = {k: [] for k in sides}
for _ in range(rounds):
    for k, (extra, _) in sides.items():
        if k == "baseline":
            cmd, cwd = [baseline] + base[1:], os.environ["BASELINE_CWD"]
        else:
            cmd, cwd = base + extra, None
        r = json.loads(subprocess.run(cmd, cwd=cwd, capture_output=True, text=True, check=True).stdout)
        runs[k].append(r)
        rate = f", {r['flops'] / 1e9:.1f} GFLOP, {r['gflops']:.1f} GFLOP/s, {100 * r['fraction_of_peak']:.1f} % of {r['peak_gflops']:.0f}" if "flops" in r else ""
        print(f"{k:8} {r['median_ms']:.0f} ms/step{rate}", flush=True)
med = {k: statistics.median(x["median_ms"] for x in v) for k, v in runs.items()}
speedup = med["burn"] / med["ours"]
vs_baseline = med["baseline"] / med["ours"] if baseline else None
command = f"scripts/bench.sh paig {system} {batch} {steps} {rounds}"
ours = runs["ours"]
flops_ours = ours[0]["flops"]
peak = statistics.median(x["peak_gflops"] for v in runs.values() for x in v if "peak_gflops" in x)
frac = flops_ours / (med["ours"] * 1e-3) / 1e9 / peak
if baseline:
    command = f"BASELINE=... BASELINE_LABEL='{sides['baseline'][1]}' " + command
res = {"command": command, "date": datetime.date.today().isoformat(), "machine": os.environ["BENCH_MACHINE"],
       "batch": batch, "runs": runs, "median_ms": med, "speedup": round(speedup, 2),
       "speedup_vs_baseline": round(vs_baseline, 2) if baseline else None,
       "peak_gflops": peak, "fraction_of_peak": round(frac, 3)}
print(f"{system} paig: ours {med['ours']:.0f} ms, burn's {med['burn']:.0f} ms: {speedup:.2f}x; ours at {100 * frac:.1f} % of the peak" + (f"; {vs_baseline:.2f}x the baseline's {med['baseline']:.0f} ms" if baseline else ""))
stem = f"results/bench_train_step_{system}_paig"
with open(stem + ".json", "w") as f:
    json.dump(res, f, indent=2); f.write("\n")
def row(k, r):
    if "flops" not in r:
        return f"| {sides[k][1]} | {r['median_ms']:.0f} | - | - | - | - |\n"
    return f"| {sides[k][1]} | {r['median_ms']:.0f} | {r['flops'] / 1e9:.1f} | {r['gflops']:.1f} | {r['peak_gflops']:.0f} | {100 * r['fraction_of_peak']:.1f} % |\n"
rows = "".join(row(k, runs[k][i]) for i in range(rounds) for k in sides)
extra = (f" The older binary ({sides['baseline'][1]}, which counts no FLOPs) took {med['baseline']:.0f} ms: "
         f"ours is **{vs_baseline:.2f}x** faster than it.") if baseline else ""
with open(stem + ".md", "w") as f:
    f.write(f"""# Training-step benchmark: PAIG on the {system}

Command: `{command}` ({res['date']}, {res['machine']}).

`lagvae bench train-step --system {system} --variant paig --batch {batch} --steps {steps} --warmup 1 --threads {cores}`,
one process per row, the two sides alternating. FLOPs are the step's counted products (forward and
backward, `src/model/flops.rs`: dense layers, convolutions, and the sparse layers by their inputs'
non-zeros, so our sparse heads count fewer); the peak is the f32 matmul rate of the same threads
measured in the same process.

| implementation | median ms/step | GFLOP a step | GFLOP/s | peak GFLOP/s | of peak |
|---|---|---|---|---|---|
{rows}
Median of the medians: ours {med['ours']:.0f} ms, burn's {med['burn']:.0f} ms: **{speedup:.2f}x**. Ours runs
its {flops_ours / 1e9:.1f} GFLOP at **{100 * frac:.1f} %** of the median peak ({peak:.0f} GFLOP/s).{extra}
""")
PY
  exit 0
fi

if [ "$what" = malloc ]; then
  # Each run is its own process: the settings are made once, at start.
  python3 - "$bin" "${2:-pendulum}" "${3:-paig}" "${4:-1}" "${5:-3}" "${6:-2}" "${7:-512}" <<'PY'
import datetime, json, os, resource, statistics, subprocess, sys
bin, system, variant = sys.argv[1], sys.argv[2], sys.argv[3]
threads, steps, rounds, batch = (int(x) for x in sys.argv[4:8])
cmd = [bin, "bench", "train-step", "--system", system, "--variant", variant, "--threads", str(threads),
       "--batch", str(batch), "--steps", str(steps), "--warmup", "1", "--json"]
# name -> (LAGVAE_MALLOC value, table label)
modes = {
    "kept": (None, "src/platform/malloc.rs (kept)"),
    "one-arena": ("one-arena", "kept, and one arena (`LAGVAE_MALLOC=one-arena`)"),
    "default": ("default", "glibc defaults (`LAGVAE_MALLOC=default`)"),
}
runs = {k: [] for k in modes}
for _ in range(rounds):
    for name, (value, _) in modes.items():
        env = dict(os.environ)
        env.pop("LAGVAE_MALLOC", None)
        if value:
            env["LAGVAE_MALLOC"] = value
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        out = subprocess.run(cmd, env=env, capture_output=True, text=True, check=True).stdout
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
        r = json.loads(out)
        r["process_user_s"] = round(after.ru_utime - before.ru_utime, 2)
        r["process_sys_s"] = round(after.ru_stime - before.ru_stime, 2)
        r["process_minor_faults"] = after.ru_minflt - before.ru_minflt
        runs[name].append(r)
        print(f"{name:8} median {r['median_ms']:.1f} ms/step, process user {r['process_user_s']} s, sys {r['process_sys_s']} s, {r['process_minor_faults']} minor faults", flush=True)
med = {k: statistics.median(x["median_ms"] for x in v) for k, v in runs.items()}
ratios = {k: round(med[k] / med["kept"], 2) for k in ("one-arena", "default")}
command = f"scripts/bench.sh malloc {system} {variant} {threads} {steps} {rounds} {batch}"
res = {"command": command, "date": datetime.date.today().isoformat(), "machine": os.environ["BENCH_MACHINE"],
       "batch": batch, "runs": runs, "median_ms": med,
       "one_arena_time_ratio": ratios["one-arena"], "speedup_vs_glibc_defaults": ratios["default"]}
print(f"{system} {variant}: {med['kept']:.1f} ms/step kept, {med['one-arena']:.1f} with one arena ({ratios['one-arena']:.2f} of it), {med['default']:.1f} with glibc's defaults ({ratios['default']:.2f}x)")
stem = f"results/bench_malloc_{system}_{variant}"
with open(stem + ".json", "w") as f:
    json.dump(res, f, indent=2); f.write("\n")
rows = "".join(
    f"| {modes[k][1]} | {r['median_ms']:.1f} | {r['process_user_s']} | {r['process_sys_s']} | {r['process_minor_faults']} |\n"
    for i in range(rounds) for k in modes for r in [runs[k][i]])
with open(stem + ".md", "w") as f:
    f.write(f"""# Allocator benchmark: {system} {variant}

Command: `{command}` ({res['date']}, {res['machine']}).

`lagvae bench train-step --system {system} --variant {variant} --threads {threads} --batch {batch} --steps {steps}`, one
process per row, the three settings alternating. CPU time, kernel time and minor page faults are the
whole process's (start, data and warm-up included); on cores shared with other work they are
steadier than the wall-clock medians.

| allocator | median ms/step | process user s | process sys s | minor faults |
|---|---|---|---|---|
{rows}
Median of the medians: {med['kept']:.1f} ms with the settings, {med['one-arena']:.1f} ms with one arena
as well ({ratios['one-arena']:.2f} of the kept time), {med['default']:.1f} ms with glibc's defaults ({ratios['default']:.2f}x).
""")
PY
  exit 0
fi
venv="$root/third_party/bench-venv"
[ -x "$venv/bin/python" ] || python3 -m venv "$venv"
need_py() { # module pip-spec
  if ! "$venv/bin/python" -c "import $1" 2>/dev/null; then
    echo "[bench] installing $2 into third_party/bench-venv"
    "$venv/bin/pip" install --quiet "$2"
  fi
}

if [ "$what" = train-step ]; then
  need_py torch torch
  if [ "$system" = all ]; then systems="pendulum cartpole acrobot"; else systems="$system"; fi
  for system in $systems; do
  echo "[bench] lagvae bench train-step --system $system --threads $cores"
  ours=$("$bin" bench train-step --system "$system" --threads "$cores" --steps "$steps" --json)
  echo "$ours"
  echo "[bench] benches/torch_reference.py --system $system --threads $cores"
  theirs=$("$venv/bin/python" benches/torch_reference.py --system "$system" --threads "$cores" --steps "$steps")
  echo "$theirs"
  python3 - "$ours" "$theirs" "$cores" <<'PY'
import datetime, json, os, sys
ours, theirs, cores = json.loads(sys.argv[1]), json.loads(sys.argv[2]), int(sys.argv[3])
ratio = theirs["median_ms"] / ours["median_ms"]
system = ours["system"]
res = {"command": f"scripts/bench.sh train-step {system} {ours['steps']}", "date": datetime.date.today().isoformat(),
       "machine": os.environ["BENCH_MACHINE"], "lagvae": ours, "pytorch": theirs, "speedup_vs_pytorch": round(ratio, 2)}
print(f"{system}: lagvae {ours['median_ms']:.1f} ms/step, PyTorch {theirs['median_ms']:.1f} ms/step: {ratio:.2f}x")
with open(f"results/bench_train_step_{system}.json", "w") as f:
    json.dump(res, f, indent=2); f.write("\n")
with open(f"results/bench_train_step_{system}.md", "w") as f:
    f.write(f"""# Training-step benchmark: {system}

Command: `{res['command']}` ({res['date']}, {res['machine']}).

Full training step (forward, backward, Adam) of the {system} Lagrangian caVAE, batch {ours['batch']},
{cores} threads, median of {ours['steps']} steps after warm-up, random sparse frames of the real shape.

| implementation | median ms | min | max |
|---|---|---|---|
| lagvae (burn 0.22 flex, fused spatial transformer and activations) | {ours['median_ms']:.1f} | {ours['min_ms']:.1f} | {ours['max_ms']:.1f} |
| benches/torch_reference.py (PyTorch {theirs['torch']} eager, double backward) | {theirs['median_ms']:.1f} | {theirs['min_ms']:.1f} | {theirs['max_ms']:.1f} |

lagvae is {ratio:.2f}x the speed of the PyTorch reference. Its step's products (forward and
backward, counted by `src/model/flops.rs`) are {ours['flops'] / 1e9:.2f} GFLOP: {ours['gflops']:.1f} GFLOP/s,
{100 * ours['fraction_of_peak']:.1f} % of the {ours['peak_gflops']:.0f} GFLOP/s f32 matmul peak of these
threads measured in the same process. Most of a caVAE step is not products (the spatial
transformer's sampling, activations, the small n x n algebra of the dynamics), so this fraction
is low by construction; the PyTorch ratio is the goal that applies.
""")
PY
  done
  exit 0
fi

need_py mujoco "mujoco==3.17.0"

# Both sides get the same Mesa settings.
export LP_NUM_THREADS=0 MUJOCO_GL=egl
tmp="$(mktemp -d)"
trap 'rm -rf "$tmp"' EXIT

time_generate() { # workers system -> nanoseconds of the whole command
  local start end
  start=$(date +%s%N)
  "$bin" generate --system "$2" --out "$tmp/$2-$1" --workers "$1" 2> "$tmp/log" || { cat "$tmp/log" >&2; exit 1; }
  end=$(date +%s%N)
  tail -n 1 "$tmp/log" >&2
  rm -rf "$tmp/$2-$1"
  echo $((end - start))
}

case "$system" in pendulum) frames=$((512 * 20 * 5)) ;; *) frames=$((512 * 20 * 9)) ;; esac

echo "[bench] lagvae generate --system $system ($frames frames), $cores workers"
t_all=$(time_generate "$cores" "$system")
echo "[bench] lagvae generate --system $system, 1 worker"
t_one=$(time_generate 1 "$system")
echo "[bench] benches/mujoco_reference.py --system $system"
py_json=$("$venv/bin/python" benches/mujoco_reference.py --system "$system")
echo "$py_json"
t_py=$(python3 -c "import json,sys; print(int(json.loads(sys.argv[1])['seconds'] * 1e9))" "$py_json")

echo "[bench] all three default data sets, $cores workers"
t_three=0
for s in pendulum cartpole acrobot; do
  t=$(time_generate "$cores" "$s")
  t_three=$((t_three + t))
done

python3 - "$system" "$frames" "$cores" "$t_all" "$t_one" "$t_py" "$t_three" <<'PY'
import datetime, json, os, sys
system, frames, cores = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
t_all, t_one, t_py, t_three = (int(x) / 1e9 for x in sys.argv[4:8])
res = {
    "command": f"scripts/bench.sh generate {system}",
    "date": datetime.date.today().isoformat(),
    "machine": os.environ["BENCH_MACHINE"],
    "system": system,
    "frames": frames,
    "lagvae_all_cores_s": round(t_all, 2),
    "lagvae_one_worker_s": round(t_one, 2),
    "python_mujoco_s": round(t_py, 2),
    "lagvae_all_cores_frames_per_s": round(frames / t_all),
    "lagvae_one_worker_frames_per_s": round(frames / t_one),
    "python_mujoco_frames_per_s": round(frames / t_py),
    "ratio_all_cores_vs_python": round(t_py / t_all, 2),
    "ratio_one_worker_vs_python": round(t_py / t_one, 2),
    "three_default_data_sets_s": round(t_three, 1),
    "note": "lagvae times are whole commands (simulate, render, write both safetensors files with fsync); the Python baseline only simulates and renders into memory.",
}
print(json.dumps(res, indent=2))
with open("results/bench_generate.json", "w") as f:
    json.dump(res, f, indent=2); f.write("\n")
with open("results/bench_generate.md", "w") as f:
    f.write(f"""# Data-set generation benchmark

Command: `{res['command']}` ({res['date']}, {res['machine']}).

Default {system} data set: {frames} frames (512 initial conditions x controls x 20 frames), simulated
with MuJoCo 3.17.0 (RK4, 10 substeps per frame) and rendered off-screen through EGL (Mesa llvmpipe).

| run | seconds | frames/s | vs Python |
|---|---|---|---|
| `lagvae generate` ({cores} workers) | {t_all:.2f} | {frames / t_all:.0f} | {t_py / t_all:.2f}x |
| `lagvae generate --workers 1` | {t_one:.2f} | {frames / t_one:.0f} | {t_py / t_one:.2f}x |
| `benches/mujoco_reference.py` (mujoco Python, 1 process) | {t_py:.2f} | {frames / t_py:.0f} | 1.00x |

All three default data sets (pendulum, cartpole, acrobot) back to back: {t_three:.1f} s.

{res['note']}
""")
PY
