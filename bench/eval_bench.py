"""Evaluation rollouts per minute, fovea against a Python evaluation loop (issue 14, item 5).

fovea: `fovea eval` of a policy (default: the CPU protocol's published crop+8obs weights) on
thread-needle in distribution, N environments side by side (inference batched across them,
each new frame encoded once), for each visual profile; timed from the process's start to its
end and read back from its episodes.jsonl.

Python: the loop LeRobot's evaluation runs over a synchronous vector of gym environments, on
the same scene: fovea's assembled MJCF in the `mujoco` package, N environments stepped one
after the other (sim_bench.ReplayEnv: 3 interpolated control ticks of 20 physics steps, the
reward's contact scan and sensor tests, one 320x240 render of zed_cam_left), every frame
resized to the policy's input, and every 8 steps one chunk from the PyTorch twin of the same
policy (bench/policy_torch.py, same preset, variant and head) at batch N over the last T
frames of each environment's history (re-encoded, as the twin has no feature cache). The
twin's weights are random, so its actions would not do the task: the environments execute
the joint targets of `fovea sim bench`'s motion (every joint swinging ±0.1 rad at 0.5 Hz,
`--actions-out`) instead, for the full 91 steps. fovea's rollouts end at success, so both are also given as env steps/s
(inference included) and as rollouts/min of 91 steps. The loop runs in its own Python
process, timed from that process's start (interpreter and imports included, as fovea's time
includes loading libtorch). The fixed swing touches nothing, so its physics is lighter than a
policy's rollout, whose grasps give the solver contacts.

Run through bench/run_eval_bench.sh, which builds fovea and passes the paths.
"""

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time

os.environ.setdefault("MUJOCO_GL", "egl")
import mujoco  # noqa: E402
import numpy as np  # noqa: E402
import torch  # noqa: E402
import torch.nn.functional as F  # noqa: E402

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
import policy_torch  # noqa: E402
from sim_bench import ReplayEnv  # noqa: E402

STEPS_PER_EPISODE = 91  # thread-needle at the policy rate (SPEC §4)
EXECUTE = 8  # actions executed per chunk (the CPU protocol's execution)


def as_state(x):
    """The policy's 21-D joint state from a joint vector (truncated or zero-padded)."""
    v = np.zeros(21, dtype=np.float32)
    x = np.asarray(x, dtype=np.float32)[:21]
    v[: len(x)] = x
    return torch.from_numpy(v)


def python_loop(mjcf, replay, envs, episodes, preset, variant, head, time_scale):
    """Rollouts of the Python loop, from compiling the scene; returns (wall seconds, env
    steps). main() runs it in a child process and times that from its start."""
    t0 = time.perf_counter()
    model = mujoco.MjModel.from_xml_path(mjcf)
    p = policy_torch.PRESETS[preset]
    image, hist = ("fovea", variant[5:]) if variant.startswith("crop+") else \
        (("down", variant[11:]) if variant.startswith("downscaled+") else ("full", variant))
    history = int(hist.removesuffix("obs"))
    torch.manual_seed(0)
    twin = policy_torch.Policy(p, image, history, head, time_scale).eval()
    pool = [ReplayEnv(model, replay, 320, 240) for _ in range(envs)]
    ctrl = [np.asarray(replay["ctrl0"])] + [np.asarray(c) for c in replay["ctrl"]]
    h, w = p["image"]

    def frame(rgb):
        x = torch.from_numpy(rgb.copy()).permute(2, 0, 1)[None].float()
        x = F.interpolate(x, size=(h, w), mode="bilinear", align_corners=False)
        return x[0].permute(1, 2, 0).round().clamp(0, 255).to(torch.uint8)

    steps = 0
    done = 0
    while done < episodes:
        batch = pool[: min(envs, episodes - done)]
        frames = [[frame(e.reset())] for e in batch]
        states = [[as_state(replay["ctrl0"])] for _ in batch]
        for k in range(STEPS_PER_EPISODE):
            if k % EXECUTE == 0:
                # The last T observations (one per policy step; the first repeated at the start).
                def window(seq):
                    return torch.stack([seq[0]] * max(0, history - len(seq)) + seq[-history:])
                imgs = torch.stack([window(f) for f in frames])  # (N, T, h, w, 3)
                sts = torch.stack([window(s) for s in states])  # (N, T, 21)
                twin.act(imgs, sts)
            target = ctrl[min(k + 1, len(ctrl) - 1)]
            for i, e in enumerate(batch):
                state, _, rgb, _ = e.step(ctrl[min(k, len(ctrl) - 1)], target)
                frames[i].append(frame(rgb))
                states[i].append(as_state(state))
                steps += 1
        done += len(batch)
    for e in pool:
        e.close()
    return time.perf_counter() - t0, steps


def fovea_eval(fovea, checkpoint, envs, episodes, visual, threads, sim_threads, work):
    """Rollouts of `fovea eval`; returns (wall seconds, env steps, successes)."""
    out = tempfile.mkdtemp(prefix=f"eval-{visual}-{envs}-", dir=work)
    os.rmdir(out)
    cmd = [fovea, "eval", "--checkpoint", checkpoint, "--seeds", f"500000..{500000 + episodes - 1}",
           "--task-variants", "in-distribution", "--envs", str(envs), "--threads", str(threads),
           "--visual", visual, "--media", "0", "--videos", "0", "--sim-threads", str(sim_threads), "--out", out]
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    wall = time.perf_counter() - t0
    eps = []
    for root, _, files in os.walk(out):
        if "episodes.jsonl" in files:
            with open(os.path.join(root, "episodes.jsonl")) as f:
                eps += [json.loads(line) for line in f if line.strip()]
    return wall, sum(e["steps"] for e in eps), sum(bool(e["success"]) for e in eps)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--fovea", required=True, help="path to the fovea binary")
    ap.add_argument("--work", required=True, help="scratch folder")
    ap.add_argument("--checkpoint", default=os.path.join(
        HERE, "..", "docs", "results", "cpu-protocol", "weights", "crop+8obs.safetensors"))
    ap.add_argument("--policy-variant", default="crop+8obs")
    ap.add_argument("--preset", default="cpu")
    ap.add_argument("--head", default="final-adaln", help="the published crop+8obs weights' head")
    ap.add_argument("--time-scale", type=float, default=1000.0)
    ap.add_argument("--envs", default="1,10", help="environments side by side, a list")
    ap.add_argument("--episodes", type=int, default=10, help="rollouts per measurement (at least N)")
    ap.add_argument("--visual", default="cpu,decimated")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--child-python-loop", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    os.makedirs(args.work, exist_ok=True)
    mjcf = os.path.join(args.work, "scene.xml")
    actions = os.path.join(args.work, "actions.json")
    if args.child_python_loop:
        # One measurement of the Python loop (the files below were written by the parent).
        with open(actions) as f:
            replay = json.load(f)
        _, steps = python_loop(mjcf, replay, int(args.envs), args.episodes, args.preset, args.policy_variant,
                               args.head, args.time_scale)
        print(json.dumps({"env_steps": steps}))
        return
    subprocess.run([args.fovea, "sim", "export-mjcf", "--out", mjcf], check=True, stdout=subprocess.DEVNULL)
    subprocess.run([args.fovea, "sim", "bench", "--json", "--visual", "cpu", "--rounds", "1", "--env-steps", str(STEPS_PER_EPISODE),
                    "--actions-out", actions], check=True, stdout=subprocess.DEVNULL)
    with open(actions) as f:
        replay = json.load(f)

    rows = []
    for n in [int(x) for x in args.envs.split(",")]:
        episodes = max(args.episodes, n)
        # In its own process, timed from its start as fovea's is: the user waits for the
        # interpreter and the imports of torch and mujoco too.
        t0 = time.perf_counter()
        out = subprocess.run([sys.executable, __file__, "--child-python-loop", "--fovea", args.fovea, "--work",
                              args.work, "--envs", str(n), "--episodes", str(episodes), "--preset", args.preset,
                              "--policy-variant", args.policy_variant, "--head", args.head, "--time-scale",
                              str(args.time_scale), "--threads", str(args.threads)],
                             check=True, capture_output=True, text=True).stdout
        wall = time.perf_counter() - t0
        steps = json.loads(out)["env_steps"]
        rows.append(("python", "cpu", 1, n, episodes, wall, steps, None))
        # fovea with its physics on one thread (as the Python loop), then on one per core.
        runs = [(v, t) for v in args.visual.split(",") for t in ([1, 0] if n > 1 else [1])]
        for visual, sim_threads in runs:
            fw, fs, ok = fovea_eval(args.fovea, args.checkpoint, n, episodes, visual, args.threads, sim_threads,
                                    args.work)
            rows.append(("fovea", visual, sim_threads or os.cpu_count(), n, episodes, fw, fs, ok))
        for r in rows[-1 - len(runs):]:
            keys = ["impl", "visual", "sim_threads", "envs", "episodes", "wall_s", "env_steps", "successes"]
            print(json.dumps(dict(zip(keys, r))), file=sys.stderr)

    print(f"\nthread-needle, {args.policy_variant} ({args.preset} preset), {args.threads} threads, "
          f"{STEPS_PER_EPISODE}-step rollouts for Python (fovea's end at success)\n")
    print("| loop | visual | physics threads | envs | rollouts | wall (s) | rollouts/min | env steps/s | "
          "rollouts/min of 91 steps | vs Python |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    base = {}
    for impl, visual, sim_threads, n, episodes, wall, steps, ok in rows:
        per_min = 60 * episodes / wall
        rate = steps / wall
        norm = 60 * rate / STEPS_PER_EPISODE
        if impl == "python":
            base[n] = norm
        name = "Python `mujoco` + PyTorch twin" if impl == "python" else f"`fovea eval` ({ok}/{episodes} successes)"
        print(f"| {name} | {visual} | {sim_threads} | {n} | {episodes} | {wall:.1f} | {per_min:.1f} | {rate:.1f} | "
              f"{norm:.1f} | {norm / base[n]:.2f}x |")


if __name__ == "__main__":
    main()
