"""The Python baseline of `fovea dataset bench-loader` (issue 3), measured in the same run.

LeRobot 0.6.1's LeRobotDataset + torch DataLoader on the same dataset, batch size and windows:
8 observations (image, state, gaze) 3 frames apart and 16 actions 3 frames apart, shuffled.
Run through bench/run_loader_bench.sh.
"""

import argparse
import json
import subprocess
import time

import torch
from lerobot.datasets.lerobot_dataset import LeRobotDataset


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--fovea", required=True)
    ap.add_argument("--dataset", required=True)
    ap.add_argument("--batch", type=int, default=64)
    ap.add_argument("--history", type=int, default=8)
    ap.add_argument("--batches", type=int, default=10)
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args()
    torch.set_num_threads(1)

    out = subprocess.run(
        [args.fovea, "dataset", "bench-loader", args.dataset, "--json", "--batch", str(args.batch),
         "--history", str(args.history), "--batches", "200"],
        check=True, capture_output=True, text=True,
    ).stdout
    fovea = json.loads(out)

    fps = 25
    obs = [-3 * k / fps for k in range(args.history - 1, -1, -1)]
    ds = LeRobotDataset(
        "fovea/bench", root=args.dataset,
        delta_timestamps={
            "observation.images.zed_cam_left": obs,
            "observation.state": obs,
            "left_eye": obs,
            "action": [3 * k / fps for k in range(16)],
        },
    )
    loader = torch.utils.data.DataLoader(ds, batch_size=args.batch, shuffle=True, num_workers=args.workers,
                                         generator=torch.Generator().manual_seed(0))
    it = iter(loader)
    next(it)  # warm-up (worker start)
    t = time.perf_counter()
    for _ in range(args.batches):
        b = next(it)
    secs = time.perf_counter() - t
    assert tuple(b["observation.images.zed_cam_left"].shape[:2]) == (args.batch, args.history)
    lerobot = args.batches * args.batch / secs
    print(f"dataset: {fovea['frames']} frames; batch {args.batch}, history {args.history}")
    print(f"  fovea   {fovea['samples_per_s']:10.0f} samples/s  (uint8 cache built once in {fovea['cache_build_s']:.1f} s)")
    print(f"  lerobot {lerobot:10.0f} samples/s  (DataLoader, {args.workers} workers)")
    print(f"  ratio   {fovea['samples_per_s'] / lerobot:10.1f}x")


if __name__ == "__main__":
    main()
