"""Loads an accelerated LeRobot v3.0 export with LeRobot's own `LeRobotDataset` and checks, for
every frame, that the chunk LeRobot serves (`delta_timestamps` over K actions, with
`action_is_pad`) is exactly the frame's plan in RUN/plan.json, and, for every camera video, that
the image LeRobot serves is exactly frame `index` of the exported mp4 (decoded straight through
by PyAV, which our decoder matches byte for byte: crates/video/tests/decode.rs); its PSNR against
the planned source frame is reported (the re-encoding loss: CRF 30 twice). A check against the format's own loader, not a test
dependency:

    python -m venv .venv-lerobot && .venv-lerobot/bin/pip install lerobot==0.4.4
    .venv-lerobot/bin/python scripts/check_lerobot_export.py RUN SOURCE_DIR EXPORT_DIR

SOURCE_DIR is the ACT/ALOHA HDF5 folder or the LeRobot dataset the export was made from.
"""

import json
import os
import sys

import av
import h5py
import numpy as np


def main():
    run, source, export = sys.argv[1:4]
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    plan = json.load(open(os.path.join(run, "plan.json")))
    k = plan["chunk"]
    info = json.load(open(os.path.join(export, "meta", "info.json")))
    fps = info["fps"]
    ds = LeRobotDataset("local/demospeedup-export", root=export, delta_timestamps={"action": [i / fps for i in range(k)]}, video_backend="pyav")
    cams = [key for key, f in info["features"].items() if f["dtype"] == "video"]
    lerobot_source = os.path.exists(os.path.join(source, "meta", "info.json"))
    src_ds = LeRobotDataset("local/demospeedup-source", root=source, video_backend="pyav") if lerobot_source else None
    plans = {e["episode"]: e for e in plan["episodes"]}
    actions, images = {}, {}
    checked, worst, psnrs = 0, float("inf"), []
    straight = {}
    for c in cams:
        path = os.path.join(export, info["video_path"].format(video_key=c, chunk_index=0, file_index=0))
        with av.open(path) as container:
            straight[c] = [f.to_ndarray(format="rgb24").astype(np.float64) for f in container.decode(container.streams.video[0])]
    for idx in range(len(ds)):
        item = ds[idx]
        src_ep = int(item["source.episode_index"])
        obs = int(item["source.observation_index"])
        if src_ep not in actions:
            if lerobot_source:
                lo = int(src_ds.meta.episodes["dataset_from_index"][src_ep])
                hi = int(src_ds.meta.episodes["dataset_to_index"][src_ep])
                rows = src_ds.hf_dataset.select(range(lo, hi))
                actions[src_ep] = np.stack([np.asarray(a) for a in rows["action"]])
                images[src_ep] = lo
            else:
                with h5py.File(os.path.join(source, f"episode_{src_ep}.hdf5"), "r") as f:
                    actions[src_ep] = f["/action"][()]
                    images[src_ep] = {c: f[f"/observations/images/{c.removeprefix('observation.images.')}"][()] for c in cams}
        for c in cams:
            got = np.round(item[c].numpy().transpose(1, 2, 0) * 255)
            assert np.array_equal(got, straight[c][idx]), f"frame {idx} camera {c}: LeRobot's image is not frame {idx} of the export's video"
            if lerobot_source:
                want = np.round(src_ds[images[src_ep] + obs][c].numpy().transpose(1, 2, 0) * 255)
            else:
                want = images[src_ep][c][obs].astype(np.float64)
            mse = np.mean((got - want) ** 2)
            psnr = float("inf") if mse == 0 else 10 * np.log10(255**2 / mse)
            worst = min(worst, psnr)
            psnrs.append(psnr)
        want_idx = plans[src_ep]["indices"][obs]
        want_pad = plans[src_ep]["pad"][obs]
        got = item["action"].numpy()
        pad = item["action_is_pad"].numpy()
        assert list(pad) == list(want_pad), f"frame {idx}: pad {pad} vs plan {want_pad}"
        for j in range(k):
            if not want_pad[j]:
                assert np.array_equal(got[j], actions[src_ep][want_idx[j]]), f"frame {idx} target {j}"
        checked += 1
    shown = f"; cameras {cams}: every image LeRobot serves is the exported video's frame; PSNR against the planned source frame median {np.median(psnrs):.1f} dB, worst {worst:.1f} dB" if cams else ""
    print(f"LeRobotDataset loaded {len(ds)} frames in {ds.num_episodes} episodes; every chunk equals its plan (K = {k}); {checked} frames checked{shown}")


if __name__ == "__main__":
    main()
