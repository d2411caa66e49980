"""Drives the policy benchmark: fovea (`fovea policy bench`) and the PyTorch implementation
(bench/policy_torch.py) in alternation, one process per measurement so that each peak RSS is
its own, and prints a Markdown table with the ratios (fovea / PyTorch; < 1 is better).

    python bench/policy_bench.py --fovea target/release/fovea --preset cpu \
        --policy-variants 1obs,8obs,crop+1obs,crop+8obs --steps 5 --inference --json out.jsonl
"""

import argparse
import json
import os
import subprocess
import sys

HERE = os.path.dirname(os.path.abspath(__file__))


def run(cmd, env):
    out = subprocess.run(cmd, capture_output=True, text=True, env=env)
    if out.returncode != 0:
        sys.stderr.write(out.stderr)
        raise SystemExit(f"failed: {' '.join(cmd)}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--fovea", required=True)
    ap.add_argument("--preset", default="cpu")
    ap.add_argument("--policy-variants", "--variants", dest="variants", default="1obs,8obs,crop+1obs,crop+8obs,downscaled+1obs,downscaled+8obs")
    ap.add_argument("--batch-size", type=int)
    ap.add_argument("--steps", type=int, default=5)
    ap.add_argument("--repeats", type=int, default=1, help="alternating runs per implementation")
    ap.add_argument("--inference", action="store_true")
    ap.add_argument("--device", default="auto")
    ap.add_argument("--threads", type=int)
    ap.add_argument("--json", help="append every measurement to this JSONL file")
    a = ap.parse_args()
    env = dict(os.environ)
    common = ["--preset", a.preset, "--steps", str(a.steps), "--device", a.device]
    if a.batch_size:
        common += ["--batch-size", str(a.batch_size)]
    if a.threads:
        common += ["--threads", str(a.threads)]
    if a.inference:
        common += ["--inference"]
    rows = []
    for v in a.variants.split(","):
        res = {"fovea": [], "pytorch": []}
        for _ in range(a.repeats):
            res["fovea"].append(run([a.fovea, "policy", "bench", "--policy-variant", v] + common, env))
            res["pytorch"].append(run([sys.executable, os.path.join(HERE, "policy_torch.py"), "--policy-variant", v] + common, env))
        for impl in res:
            for r in res[impl]:
                print(json.dumps(r), file=sys.stderr)
                if a.json:
                    with open(a.json, "a") as f:
                        f.write(json.dumps(r) + "\n")
        best = {k: min(rs, key=lambda r: r["step_ms"]) for k, rs in res.items()}
        f, p = best["fovea"], best["pytorch"]
        if f["parameters"] != p["parameters"]:
            raise SystemExit(f"{v}: parameter counts differ: fovea {f['parameters']} vs PyTorch {p['parameters']}")
        mem = "cuda_process_bytes" if "cuda_process_bytes" in f else "peak_rss_bytes"
        pmem = "cuda_peak_allocated_bytes" if mem == "cuda_process_bytes" else "peak_rss_bytes"
        rows.append((v, f, p, mem, pmem))
    dev = rows[0][1]["device"]
    print(f"\npreset {a.preset}, batch {rows[0][1]['batch']}, device {dev}, threads {rows[0][1]['threads']}, "
          f"median of {a.steps} steps after a warm-up, best of {a.repeats} alternating runs\n")
    head = "| variant | parameters | fovea step (ms) | PyTorch step (ms) | time ratio | fovea peak (MiB) | PyTorch peak (MiB) | memory ratio |"
    if a.inference:
        head += " fovea act b1 / b10 (ms) | PyTorch act b1 / b10 (ms) |"
    print(head)
    print("|" + "---|" * (head.count("|") - 1))
    for v, f, p, mem, pmem in rows:
        line = (f"| {v} | {f['parameters']:,} | {f['step_ms']:.0f} | {p['step_ms']:.0f} | {f['step_ms'] / p['step_ms']:.2f} | "
                f"{f[mem] / 2**20:.0f} | {p[pmem] / 2**20:.0f} | {f[mem] / p[pmem]:.2f} |")
        if a.inference:
            line += (f" {f['act_b1_ms']:.0f} / {f['act_b10_ms']:.0f} | {p['act_b1_ms']:.0f} / {p['act_b10_ms']:.0f} |")
        print(line)


if __name__ == "__main__":
    main()
