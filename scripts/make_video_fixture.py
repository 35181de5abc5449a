"""Writes fixtures/lerobot_video/: camera videos made by LeRobot 0.4.4's own encoder paths and
the frames LeRobot's own loader decodes from them (PyAV backend), for crates/data/tests/video.rs
and crates/video/tests/decode.rs. Run in the LeRobot venv (README, "Checks against LeRobot"):

    python3 -m venv .venv-lerobot && .venv-lerobot/bin/pip install lerobot==0.4.4
    .venv-lerobot/bin/python scripts/make_video_fixture.py

What it writes (all tiny, 64x48):
- dataset/: a LeRobot v3.0 dataset recorded with `LeRobotDataset.create` / `add_frame` /
  `save_episode` (libsvtav1, yuv420p, GOP 2, CRF 30: LeRobot's defaults), two episodes (10 and 14
  frames) in one mp4, camera `observation.images.top`; plus dataset_frames.npy, the uint8
  (24, 48, 64, 3) frames `LeRobotDataset(..., video_backend="pyav")[i]` serves.
- dataset_frames_32x24.npy: PyAV's `to_ndarray(width=32, height=24, format="rgb24")` frames of
  the dataset's mp4 (a resize while converting, as `train --image-size 32x24` decodes).
- h264_bframes.mp4 / hevc_bframes.mp4: 20 frames through PyAV with B-frames and a GOP of 12
  (so the mp4 has negative DTS and an edit list); *_frames.npy are PyAV's `to_ndarray("rgb24")`
  frames for them and *_times.npy their presentation times.
"""

import json
import os
import shutil
import sys

import av
import numpy as np

H, W, FPS = 48, 64, 30
OUT = os.path.join(os.path.dirname(__file__), "..", "fixtures", "lerobot_video")


def frame(i):
    """A frame with smooth gradients and a moving block (compressible, but not trivially)."""
    y, x = np.mgrid[0:H, 0:W]
    img = np.stack(
        [(x * 4 + i * 7) % 256, (y * 5 + i * 3) % 256, ((x + y) * 2 + i * 11) % 256], axis=-1
    ).astype(np.uint8)
    r, c = (i * 3) % (H - 12), (i * 5) % (W - 12)
    img[r : r + 12, c : c + 12] = [250, 40, 40]
    return img


def pyav_frames(path):
    with av.open(path) as c:
        s = c.streams.video[0]
        frames, times = [], []
        for f in c.decode(s):
            frames.append(f.to_ndarray(format="rgb24"))
            times.append(float(f.pts * s.time_base))
    return np.stack(frames), np.array(times)


def bframes(codec, name):
    path = os.path.join(OUT, name)
    with av.open(path, "w") as c:
        s = c.add_stream(codec, FPS, options={"g": "12", "bf": "3"} if codec == "libx264" else {"x265-params": "keyint=12:bframes=3:log-level=none"})
        s.pix_fmt, s.width, s.height = "yuv420p", W, H
        for i in range(20):
            for p in s.encode(av.VideoFrame.from_ndarray(frame(i), format="rgb24")):
                c.mux(p)
        for p in s.encode():
            c.mux(p)
    frames, times = pyav_frames(path)
    stem = name.rsplit(".", 1)[0]
    np.save(os.path.join(OUT, f"{stem}_frames.npy"), frames)
    np.save(os.path.join(OUT, f"{stem}_times.npy"), times)
    with av.open(path) as c:
        dts = [p.dts for p in c.demux(c.streams.video[0]) if p.dts is not None]
    print(f"{name}: {len(frames)} frames, first DTS {dts[0]} (negative: {dts[0] < 0})")


def dataset():
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    root = os.path.join(OUT, "dataset")
    shutil.rmtree(root, ignore_errors=True)
    features = {
        "observation.state": {"dtype": "float32", "shape": (2,), "names": ["a", "b"]},
        "action": {"dtype": "float32", "shape": (2,), "names": ["a", "b"]},
        "observation.images.top": {"dtype": "video", "shape": (H, W, 3), "names": ["height", "width", "channels"]},
    }
    ds = LeRobotDataset.create("local/video-fixture", FPS, features, root=root, use_videos=True)
    k = 0
    for length in (10, 14):
        for t in range(length):
            ds.add_frame({
                "observation.state": np.array([k, t], np.float32),
                "action": np.array([t, -k], np.float32),
                "observation.images.top": frame(k),
                "task": "fixture",
            })
            k += 1
        ds.save_episode()
    ds.finalize()
    loaded = LeRobotDataset("local/video-fixture", root=root, video_backend="pyav")
    frames = []
    for i in range(len(loaded)):
        img = loaded[i]["observation.images.top"].numpy()  # (3, H, W) floats in [0, 1]
        frames.append(np.round(img.transpose(1, 2, 0) * 255).astype(np.uint8))
    np.save(os.path.join(OUT, "dataset_frames.npy"), np.stack(frames))
    print(f"dataset: {len(loaded)} frames in {loaded.num_episodes} episodes")


def resized():
    path = os.path.join(OUT, "dataset", "videos", "observation.images.top", "chunk-000", "file-000.mp4")
    with av.open(path) as c:
        frames = [f.to_ndarray(width=W // 2, height=H // 2, format="rgb24") for f in c.decode(c.streams.video[0])]
    np.save(os.path.join(OUT, f"dataset_frames_{W // 2}x{H // 2}.npy"), np.stack(frames))


def main():
    os.makedirs(OUT, exist_ok=True)
    if sys.argv[1:] == ["--resized"]:  # only the resized reference, from the committed dataset
        return resized()
    dataset()
    resized()
    bframes("libx264", "h264_bframes.mp4")
    bframes("libx265", "hevc_bframes.mp4")
    json.dump(
        {"lerobot": __import__("lerobot").__version__, "av": av.__version__, "ffmpeg": {k: list(v) for k, v in av.library_versions.items()}},
        open(os.path.join(OUT, "versions.json"), "w"),
        indent=1,
    )


if __name__ == "__main__":
    sys.exit(main())
