"""Converts a fovea v2.1 dataset with LeRobot's own v2.1 → v3.0 converter, then loads it.

Usage: python lerobot_converts_v21.py ROOT EPISODES
LeRobot's converter parses v2.1 exactly as LeRobot 0.3.x wrote it (episodes.jsonl, tasks.jsonl,
episodes_stats.jsonl, per-episode parquet files typed by their `huggingface` metadata), so a
clean conversion is a compatibility check of fovea's v2.1 output.
"""

import sys

from lerobot.datasets.lerobot_dataset import LeRobotDataset
from lerobot.scripts.convert_dataset_v21_to_v30 import convert_dataset

root, episodes = sys.argv[1], int(sys.argv[2])
convert_dataset("fovea/v21", root=root, push_to_hub=False)
ds = LeRobotDataset("fovea/v21", root=root)
assert ds.num_episodes == episodes, ds.num_episodes
frame = ds[ds.num_frames - 1]
assert tuple(frame["observation.images.zed_cam_left"].shape) == (3, 48, 64)
assert tuple(frame["left_eye"].shape) == (2,)
assert frame["task"] == "thread needle through wall", frame["task"]
print("lerobot converted and loaded the fovea v2.1 dataset:", ds.num_frames, "frames")
