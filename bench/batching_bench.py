"""Rollout invariance and its cost (issue 32): `fovea eval --batching per-rollout` against
`--batching across-envs`, measured in one run on one binary.

Part 1, invariance: the same seeds evaluated with several layouts (`--envs`, `--shard` merged,
`--sim-threads`, `--threads`) in each batching mode; every (task variant, seed) record of
episodes.jsonl is compared byte for byte with the mode's reference layout (10 environments,
2 threads) and the number of records that differ, of success flips and of episode lengths
that differ is printed per layout.

Part 2, cost: the two modes at the default settings (10 environments, 2 threads, physics on
every core) in alternating rounds; rollouts end at success, so the modes, whose rollouts
differ, are compared on environment steps per second (inference included), and the ratio of
the medians is printed beside the rollouts per minute.

Run through bench/run_batching_bench.sh, which builds fovea and passes the paths.
"""

import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))


def evaluate(fovea, checkpoint, out, seeds, variants, extra):
    """Runs `fovea eval` into `out` (removed first); returns its wall seconds."""
    shutil.rmtree(out, ignore_errors=True)
    cmd = [fovea, "eval", "--checkpoint", checkpoint, "--seeds", seeds, "--task-variants", variants,
           "--media", "0", "--videos", "0", "--out", out] + extra
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    return time.perf_counter() - t0


def records(folder):
    """episodes.jsonl as {(task variant, seed): its line, exactly as written}."""
    with open(os.path.join(folder, "episodes.jsonl")) as f:
        rows = [line.rstrip("\n") for line in f if line.strip()]
    return {(json.loads(r)["variant"], json.loads(r)["seed"]): r for r in rows}


def differences(ref, other):
    """(records that differ, success flips, lengths that differ) of `other` against `ref`."""
    differ = flips = lengths = 0
    for key, line in ref.items():
        mine = other.get(key)
        if mine is None:
            raise SystemExit(f"{key} is missing from an evaluation")
        if mine != line:
            differ += 1
            a, b = json.loads(line), json.loads(mine)
            flips += a["success"] != b["success"]
            lengths += a["steps"] != b["steps"]
    return differ, flips, lengths


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--fovea", required=True, help="path to the fovea binary")
    ap.add_argument("--work", required=True, help="scratch folder")
    ap.add_argument("--checkpoint", default=os.path.join(
        HERE, "..", "docs", "results", "cpu-protocol", "weights", "crop+8obs.safetensors"))
    ap.add_argument("--seeds", default="9300000..9300009", help="seed range of part 1 (issue 32's)")
    ap.add_argument("--task-variants", default="in-distribution,distractors")
    ap.add_argument("--cost-seeds", default="9300100..9300119", help="seed range of part 2")
    ap.add_argument("--rounds", type=int, default=3, help="alternating rounds of part 2")
    ap.add_argument("--skip-invariance", action="store_true")
    ap.add_argument("--skip-cost", action="store_true")
    args = ap.parse_args()
    os.makedirs(args.work, exist_ok=True)

    if not args.skip_invariance:
        layouts = [
            ("10 envs, 2 threads (reference)", ["--envs", "10", "--threads", "2"]),
            ("3 envs", ["--envs", "3", "--threads", "2"]),
            ("1 env", ["--envs", "1", "--threads", "2"]),
            ("10 envs, 1 physics thread", ["--envs", "10", "--threads", "2", "--sim-threads", "1"]),
            ("2 shards (3 and 10 envs), merged", None),
            ("10 envs, 1 torch thread", ["--envs", "10", "--threads", "1"]),
        ]
        print(f"\nPart 1: {args.seeds} x {args.task_variants}, {os.path.basename(args.checkpoint)}\n")
        print("| batching | layout | records that differ | success flips | lengths that differ | wall (s) |")
        print("|---|---|---|---|---|---|")
        for mode in ["per-rollout", "across-envs"]:
            ref = None
            for k, (name, extra) in enumerate(layouts):
                out = os.path.join(args.work, f"{mode}-layout{k}")
                t0 = time.perf_counter()
                if extra is None:
                    parts = []
                    for shard, envs in [(1, "3"), (2, "10")]:
                        part = f"{out}-shard{shard}"
                        evaluate(args.fovea, args.checkpoint, part, args.seeds, args.task_variants,
                                 ["--batching", mode, "--shard", f"{shard}/2", "--envs", envs, "--threads", "2"])
                        parts.append(part)
                    shutil.rmtree(out, ignore_errors=True)
                    subprocess.run([args.fovea, "eval", "merge", out] + parts, check=True,
                                   stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
                else:
                    evaluate(args.fovea, args.checkpoint, out, args.seeds, args.task_variants,
                             ["--batching", mode] + extra)
                wall = time.perf_counter() - t0
                rec = records(out)
                if ref is None:
                    ref = rec
                    cells = f"{len(rec)} records | - | -"
                else:
                    d, f, n = differences(ref, rec)
                    cells = f"{d} of {len(rec)} | {f} | {n}"
                print(f"| {mode} | {name} | {cells} | {wall:.0f} |", flush=True)

    if not args.skip_cost:
        walls = {"per-rollout": [], "across-envs": []}
        steps = {}
        for r in range(args.rounds):
            order = ["per-rollout", "across-envs"] if r % 2 == 0 else ["across-envs", "per-rollout"]
            for mode in order:
                out = os.path.join(args.work, f"cost-{mode}")
                walls[mode].append(evaluate(args.fovea, args.checkpoint, out, args.cost_seeds,
                                            "in-distribution", ["--batching", mode]))
                eps = [json.loads(line) for line in records(out).values()]
                steps[mode] = (len(eps), sum(e["steps"] for e in eps))
                print(json.dumps({"round": r, "batching": mode, "wall_s": walls[mode][-1],
                                  "env_steps": steps[mode][1]}), file=sys.stderr, flush=True)
        print(f"\nPart 2: {args.cost_seeds} in distribution, defaults (10 envs, 2 threads), "
              f"{args.rounds} alternating rounds, medians\n")
        print("| batching | rollouts | env steps | wall (s) | rollouts/min | env steps/s | vs across-envs |")
        print("|---|---|---|---|---|---|---|")
        base = steps["across-envs"][1] / statistics.median(walls["across-envs"])
        for mode in ["per-rollout", "across-envs"]:
            wall = statistics.median(walls[mode])
            n, s = steps[mode]
            print(f"| {mode} | {n} | {s} | {wall:.1f} | {60 * n / wall:.1f} | {s / wall:.1f} | "
                  f"{s / wall / base:.3f}x |")


if __name__ == "__main__":
    main()
