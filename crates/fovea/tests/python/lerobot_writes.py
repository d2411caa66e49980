"""Writes a small dataset with Python LeRobot's own writer, for fovea to read.

Usage: python lerobot_writes.py ROOT
Two episodes of 6 and 4 frames: one 48x64 image (stored as PNG, not video), a 21-D state and
action, and left_eye gaze; values chosen so that fovea can check them.
"""

import sys

import numpy as np
from lerobot.datasets.lerobot_dataset import LeRobotDataset

root = sys.argv[1]
features = {
    "observation.images.zed_cam_left": {"dtype": "image", "shape": (48, 64, 3), "names": ["height", "width", "channels"]},
    "observation.state": {"dtype": "float32", "shape": (21,), "names": None},
    "action": {"dtype": "float32", "shape": (21,), "names": None},
    "left_eye": {"dtype": "float32", "shape": (2,), "names": None},
}
ds = LeRobotDataset.create("fovea/written-by-lerobot", fps=25, root=root, features=features, robot_type="av_aloha", use_videos=False)
for episode, length in enumerate([6, 4]):
    for i in range(length):
        image = np.full((48, 64, 3), 10 * i + 100 * episode, dtype=np.uint8)
        ds.add_frame({
            "observation.images.zed_cam_left": image,
            "observation.state": np.full(21, episode + i / 10, dtype=np.float32),
            "action": np.full(21, -i, dtype=np.float32),
            "left_eye": np.array([0.5, -0.25], dtype=np.float32),
            "task": "thread the needle",
        })
    ds.save_episode()
ds.finalize()
print("written", root)
