"""Reads an accelerated ACT/ALOHA HDF5 export the way ACT's `EpisodicDataset.__getitem__`
(tonyzhaozh/act utils.py) does — attrs['sim'], /observations/qpos[start], /observations/qvel,
/observations/images/<cam>[start], /action[start:] padded to the episode length with is_pad —
and checks for every start frame that the first K actions and pad flags are the frame's plan in
RUN/plan.json. A check against the format's loader logic, not a test dependency:

    .venv-fixtures/bin/python scripts/check_act_export.py RUN SOURCE_ACT_HDF5_DIR EXPORT_DIR
"""

import json
import os
import sys

import h5py
import numpy as np


def act_item(root, start_ts):
    """ACT's slicing for one start frame (sim branch): action[start:], padded, with is_pad."""
    action = root["/action"][()]
    episode_len = action.shape[0]
    _ = root.attrs["sim"], root["/observations/qpos"][start_ts], root["/observations/qvel"][start_ts]
    rest = action[start_ts:]
    padded = np.zeros_like(action)
    padded[: len(rest)] = rest
    is_pad = np.zeros(episode_len, dtype=bool)
    is_pad[len(rest):] = True
    return padded, is_pad


def main():
    run, source, export = sys.argv[1:4]
    plan = json.load(open(os.path.join(run, "plan.json")))
    k = plan["chunk"]
    plans = {e["episode"]: e for e in plan["episodes"]}
    files = sorted(f for f in os.listdir(export) if f.startswith("episode_") and f.endswith(".hdf5"))
    checked = 0
    src_cache = {}
    for f in files:
        with h5py.File(os.path.join(export, f), "r") as root:
            src_ep = int(root["/source_episode"][0])
            obs_idx = root["/source_observation_index"][()]
            if src_ep not in src_cache:
                with h5py.File(os.path.join(source, f"episode_{src_ep}.hdf5"), "r") as s:
                    src_cache[src_ep] = s["/action"][()]
            src = src_cache[src_ep]
            for p in range(len(obs_idx)):
                chunk, is_pad = act_item(root, p)
                want_idx = plans[src_ep]["indices"][obs_idx[p]]
                want_pad = plans[src_ep]["pad"][obs_idx[p]]
                # ACT's loader pads to the episode length; the policy takes the first K.
                got_pad = list(is_pad[:k]) + [True] * max(0, k - len(is_pad))
                assert got_pad == list(want_pad), f"{f} frame {p}: pad {got_pad} vs plan {want_pad}"
                for j in range(min(k, len(chunk))):
                    if not want_pad[j]:
                        assert np.array_equal(chunk[j], src[want_idx[j]]), f"{f} frame {p} target {j}"
                checked += 1
    print(f"ACT-style loading of {len(files)} episodes: every chunk equals its plan (K = {k}); {checked} frames checked")


if __name__ == "__main__":
    main()
