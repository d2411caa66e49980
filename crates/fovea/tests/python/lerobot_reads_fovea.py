"""Loads a fovea dataset with Python LeRobot and checks what a training script relies on.

Usage: python lerobot_reads_fovea.py ROOT EPISODES [ENV_STATE_DIM TASKS]
TASKS: each episode's expected task, '|'-separated (default: thread-needle's prompt for all).
Exits non-zero (with the failing assertion) if anything is off.
"""

import sys

from lerobot.datasets.lerobot_dataset import LeRobotDataset

root, episodes = sys.argv[1], int(sys.argv[2])
env_dim = int(sys.argv[3]) if len(sys.argv) > 3 else 14
tasks = sys.argv[4].split("|") if len(sys.argv) > 4 else ["thread needle through wall"] * episodes
ds = LeRobotDataset("fovea/compat", root=root)
assert ds.num_episodes == episodes, ds.num_episodes
assert ds.fps == 25
frame = ds[3]
assert tuple(frame["observation.images.zed_cam_left"].shape) == (3, 48, 64), frame["observation.images.zed_cam_left"].shape
assert 0.0 <= float(frame["observation.images.zed_cam_left"].min()) <= float(frame["observation.images.zed_cam_left"].max()) <= 1.0
for key, dim in [("observation.state", 21), ("action", 21), ("observation.environment_state", env_dim), ("left_eye", 2), ("right_eye", 2), ("left_arm_pose", 16)]:
    assert tuple(frame[key].shape) == (dim,), (key, frame[key].shape)
# Each episode's task, read at its first frame.
episode_of = [int(e) for e in ds.hf_dataset["episode_index"]]
first_frames = [episode_of.index(e) for e in range(episodes)]
read = [ds[i]["task"] for i in first_frames]
assert read == tasks, (read, tasks)
assert all(-1.0 <= float(v) <= 1.0 for v in frame["left_eye"]), frame["left_eye"]

# Policy-style windows: 8 observations at a stride of 3 frames, 16 actions at a stride of 3.
dt = 1 / ds.fps
windows = LeRobotDataset(
    "fovea/compat",
    root=root,
    delta_timestamps={
        "observation.state": [-3 * k * dt for k in range(7, -1, -1)],
        "left_eye": [0.0],
        "action": [3 * k * dt for k in range(16)],
    },
)
first = windows[0]
assert tuple(first["observation.state"].shape) == (8, 21)
assert first["observation.state_is_pad"].tolist() == [True] * 7 + [False]
last = windows[len(windows) - 1]
assert tuple(last["action"].shape) == (16, 21)
assert bool(last["action_is_pad"][1:].all()) and not bool(last["action_is_pad"][0])
assert "observation.state" in ds.meta.stats and "observation.images.zed_cam_left" in ds.meta.stats
print("lerobot read the fovea dataset:", ds.num_episodes, "episodes,", ds.num_frames, "frames")
