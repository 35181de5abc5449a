"""Loads an accelerated LeRobot v3.0 export with LeRobot's own `LeRobotDataset` and checks, for
every frame, that the chunk LeRobot serves (`delta_timestamps` over K actions, with
`action_is_pad`) is exactly the frame's plan in RUN/plan.json. A check against the format's own
loader, not a test dependency:

    python -m venv .venv-lerobot && .venv-lerobot/bin/pip install lerobot
    .venv-lerobot/bin/python scripts/check_lerobot_export.py RUN SOURCE_ACT_HDF5_DIR EXPORT_DIR
"""

import json
import os
import sys

import h5py
import numpy as np


def main():
    run, source, export = sys.argv[1:4]
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    plan = json.load(open(os.path.join(run, "plan.json")))
    k = plan["chunk"]
    info = json.load(open(os.path.join(export, "meta", "info.json")))
    fps = info["fps"]
    ds = LeRobotDataset("local/demospeedup-export", root=export, delta_timestamps={"action": [i / fps for i in range(k)]})
    plans = {e["episode"]: e for e in plan["episodes"]}
    actions = {}
    checked = 0
    for idx in range(len(ds)):
        item = ds[idx]
        src_ep = int(item["source.episode_index"])
        obs = int(item["source.observation_index"])
        if src_ep not in actions:
            with h5py.File(os.path.join(source, f"episode_{src_ep}.hdf5"), "r") as f:
                actions[src_ep] = f["/action"][()]
        want_idx = plans[src_ep]["indices"][obs]
        want_pad = plans[src_ep]["pad"][obs]
        got = item["action"].numpy()
        pad = item["action_is_pad"].numpy()
        assert list(pad) == list(want_pad), f"frame {idx}: pad {pad} vs plan {want_pad}"
        for j in range(k):
            if not want_pad[j]:
                assert np.array_equal(got[j], actions[src_ep][want_idx[j]]), f"frame {idx} target {j}"
        checked += 1
    print(f"LeRobotDataset loaded {len(ds)} frames in {ds.num_episodes} episodes; every chunk equals its plan (K = {k}); {checked} frames checked")


if __name__ == "__main__":
    main()
