"""Physics-only control-step time of Python gym-aloha (dm_control), for BENCHMARKS.md only.

    python3 -m venv .venv-gym-aloha && .venv-gym-aloha/bin/pip install gym-aloha==0.1.5 h5py
    .venv-gym-aloha/bin/python scripts/bench_gym_aloha.py --task transfer_cube [--dataset DIR] [--episodes 4]

One control step = the task's `before_step` (action → ctrl) + `physics.step(10)` + reward, the
work `demospeedup bench-sim` times; `env.step` itself also renders three cameras.
With --dataset, replays the demonstrations' actions from their recorded object poses (as
`bench-sim --dataset`), else holds the start pose with the objects at FIXED_POSE.
"""

import argparse
import os
import time

import numpy as np
from gym_aloha.env import AlohaEnv
from gym_aloha.tasks import sim as aloha_sim

START = [0.0, -0.96, 1.16, 0.0, -0.3, 0.0, 0.0998]
# The object poses `demospeedup bench-sim` uses when holding the start pose.
FIXED_POSE = {"transfer_cube": [0.1, 0.5, 0.05, 1, 0, 0, 0], "insertion": [0.15, 0.5, 0.05, 1, 0, 0, 0, -0.15, 0.5, 0.05, 1, 0, 0, 0]}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--task", choices=["transfer_cube", "insertion"], required=True)
    ap.add_argument("--dataset")
    ap.add_argument("--episodes", type=int, default=4)
    args = ap.parse_args()
    # gym-aloha's dm_control environment, built without its renderer (no GL here): the same
    # physics, task and substeps as `gym.make(...).step`, minus the camera images.
    dm = AlohaEnv._make_env_task(None, args.task)
    physics, task = dm.physics, dm.task
    runs = []
    if args.dataset:
        import h5py
        files = sorted(f for f in os.listdir(args.dataset) if f.endswith(".hdf5"))[: args.episodes]
        for f in files:
            with h5py.File(os.path.join(args.dataset, f), "r") as h:
                runs.append((h["/observations/env_state"][0].astype(np.float64), h["/action"][()].astype(np.float64)))
    else:
        length = 400 if args.task == "transfer_cube" else 500
        runs = [(np.array(FIXED_POSE[args.task]), np.tile(np.array(START + START), (length, 1))) for _ in range(args.episodes)]
    steps, secs = 0, 0.0
    for pose, actions in runs:
        aloha_sim.BOX_POSE[0] = pose
        with physics.reset_context():
            task.initialize_episode(physics)
        t0 = time.perf_counter()
        for a in actions:
            task.before_step(a, physics)
            physics.step(dm._n_sub_steps)
            task.get_reward(physics)
        secs += time.perf_counter() - t0
        steps += len(actions)
    print(f"gym-aloha {args.task}: {steps} control steps in {secs:.3f} s = {1e3 * secs / steps:.3f} ms per step (physics only)")


if __name__ == "__main__":
    main()
