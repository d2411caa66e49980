"""Loads a fovea dataset with AV1 video features in Python LeRobot and decodes frames.

Usage: python lerobot_reads_video.py ROOT EPISODES HEIGHT WIDTH
"""

import sys

from lerobot.datasets.lerobot_dataset import LeRobotDataset

root, episodes, h, w = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), int(sys.argv[4])
ds = LeRobotDataset("fovea/video", root=root)
assert ds.num_episodes == episodes, ds.num_episodes
last = ds[ds.num_frames - 1]
image = last["observation.images.zed_cam_left"]
assert tuple(image.shape) == (3, h, w), image.shape
assert 0.05 < float(image.mean()) < 0.95, float(image.mean())
assert int(last["episode_index"]) == episodes - 1
print("lerobot decoded the fovea video dataset:", ds.num_frames, "frames")
