"""The Python baseline of `fovea sim bench` (issue 2), measured in the same run.

Loads fovea's assembled MJCF with the Python `mujoco` package and times the same env step as
fovea's policy rate: 3 control ticks with the joint target linearly interpolated, 20 physics
steps each, one mj_forward, the reward's contact scan, the state read-out, and one 320x240
render of zed_cam_left. The start state and the per-step targets come from fovea itself
(`fovea sim bench --actions-out`), so both loops replay exactly the same episode.

Run through bench/run_sim_bench.sh, which builds fovea and passes the paths.
"""

import argparse
import json
import os
import subprocess
import time

os.environ.setdefault("MUJOCO_GL", "egl")
import mujoco  # noqa: E402
import numpy as np  # noqa: E402

TICKS_PER_STEP = 3
PHYSICS_STEPS_PER_TICK = 20


class ReplayEnv:
    """One environment of the Python loop: fovea's scene in `mujoco`, its env step at the policy
    rate (what fovea's Env::step does, see the module docstring)."""

    def __init__(self, model, replay, width, height):
        self.model, self.replay = model, replay
        self.data = mujoco.MjData(model)
        self.renderer = mujoco.Renderer(model, height, width)
        self.cam = model.camera(replay["camera"]).id
        self.needle_joint = model.jnt_qposadr[model.joint("needle_joint").id]
        self.wall_joint = model.jnt_qposadr[model.joint("wall_joint").id]
        self.pin_needle, self.pin_wall = model.geom("pin-needle").id, model.geom("pin-wall").id
        self.needle_geom = model.geom("needle").id
        self.names = [model.geom(g).name for g in range(model.ngeom)]
        self.qpos_idx = [model.jnt_qposadr[model.actuator_trnid[i, 0]] for i in range(model.nu)]
        self.reset()

    def reset(self):
        """The replay's start state, rendered (the first observation)."""
        mujoco.mj_resetData(self.model, self.data)
        self.data.qpos[:] = self.replay["qpos0"]
        self.data.ctrl[:] = self.replay["ctrl0"]
        mujoco.mj_forward(self.model, self.data)
        return self.render()

    def render(self):
        self.renderer.update_scene(self.data, camera=self.cam)
        return self.renderer.render()

    def step(self, prev, target):
        model, data = self.model, self.data
        for tick in range(1, TICKS_PER_STEP + 1):
            data.ctrl[:] = prev + (target - prev) * (tick / TICKS_PER_STEP)
            for _ in range(PHYSICS_STEPS_PER_TICK):
                mujoco.mj_step(model, data)
        mujoco.mj_forward(model, data)
        # The reward's inputs as the original reads them: geom-name pairs of every contact,
        # plus the two sensor overlaps (fovea tests them with mj_geomDistance, docs/sim.md).
        touches = set()
        for c in data.contact[: data.ncon]:
            a, b = self.names[c.geom1], self.names[c.geom2]
            if "needle" in (a, b):
                touches.add(b if a == "needle" else a)
        pins = mujoco.mj_geomDistance(model, data, self.pin_needle, self.pin_wall, 0.01, None) <= 0
        in_pin = mujoco.mj_geomDistance(model, data, self.needle_geom, self.pin_wall, 0.01, None) <= 0
        state = data.qpos[self.qpos_idx].astype(np.float32)
        j, w = self.needle_joint, self.wall_joint
        env_state = np.concatenate([data.qpos[j : j + 7], data.qpos[w : w + 7]])
        return state, env_state.astype(np.float32), self.render(), (touches, pins, in_pin)

    def close(self):
        self.renderer.close()


def python_env_steps_per_s(model, replay, width, height):
    env = ReplayEnv(model, replay, width, height)
    ctrl = [np.asarray(c) for c in replay["ctrl"]]
    env.step(np.asarray(replay["ctrl0"]), ctrl[0])  # warm-up, as fovea's bench does
    t = time.perf_counter()
    for k in range(1, len(ctrl)):
        env.step(ctrl[k - 1], ctrl[k])
    rate = (len(ctrl) - 1) / (time.perf_counter() - t)

    # Physics alone and rendering alone, for the breakdown.
    t = time.perf_counter()
    for _ in range(5000):
        mujoco.mj_step(model, env.data)
    physics = 5000 / (time.perf_counter() - t)
    t = time.perf_counter()
    for _ in range(100):
        env.render()
    fps = 100 / (time.perf_counter() - t)
    env.close()
    return rate, physics, fps


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--fovea", required=True, help="path to the fovea binary")
    ap.add_argument("--work", required=True, help="scratch folder")
    ap.add_argument("--env-steps", type=int, default=200)
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    os.makedirs(args.work, exist_ok=True)
    mjcf = os.path.join(args.work, "scene.xml")
    actions = os.path.join(args.work, "actions.json")
    subprocess.run([args.fovea, "sim", "export-mjcf", "--out", mjcf], check=True, stdout=subprocess.DEVNULL)
    model = mujoco.MjModel.from_xml_path(mjcf)

    rows = []
    for r in range(args.repeats):
        out = subprocess.run(
            [args.fovea, "sim", "bench", "--json", "--visual", "cpu", "--rounds", "1", "--env-steps", str(args.env_steps), "--actions-out", actions],
            check=True, capture_output=True, text=True,
        ).stdout
        fovea = json.loads(out)
        with open(actions) as f:
            replay = json.load(f)
        py_rate, py_physics, py_fps = python_env_steps_per_s(model, replay, 320, 240)
        fovea_fps = dict(fovea["render_fps"])["zed_cam_left"]
        rows.append((fovea["env_steps_per_s"], py_rate, fovea["physics_steps_per_s"], py_physics, fovea_fps, py_fps))
        print(f"run {r + 1}: env steps/s fovea {fovea['env_steps_per_s']:.1f}  python {py_rate:.1f}  "
              f"ratio {fovea['env_steps_per_s'] / py_rate:.2f}x")

    med = np.median(np.asarray(rows), axis=0)
    print()
    print("median over %d runs (one 320x240 camera, policy rate, same MJCF and steps)" % args.repeats)
    print(f"  env steps/s        fovea {med[0]:8.1f}   python {med[1]:8.1f}   ratio {med[0] / med[1]:.2f}x")
    print(f"  physics steps/s    fovea {med[2]:8.0f}   python {med[3]:8.0f}   ratio {med[2] / med[3]:.2f}x")
    print(f"  zed_cam_left fps   fovea {med[4]:8.1f}   python {med[5]:8.1f}   ratio {med[4] / med[5]:.2f}x")


if __name__ == "__main__":
    main()
