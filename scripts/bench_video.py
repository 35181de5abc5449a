"""Video decode throughput against LeRobot's readers, same file, same machine (BENCHMARKS.md,
"LeRobot videos"). Writes a 640x480 AV1 episode with LeRobot 0.4.4's own `encode_video_frames`
(libsvtav1, yuv420p, GOP 2, CRF 30), then times decoding every frame to RGB with PyAV (as
LeRobot's pyav backend does: seek, decode forward, `to_ndarray("rgb24")`) and torchcodec, and ours:

    .venv-lerobot/bin/python scripts/bench_video.py OUT_DIR [FRAMES]
    cargo run --release -p demospeedup-video --example bench_decode -- OUT_DIR/episode.mp4

torchcodec loads the system FFmpeg: on Debian 12 its FFmpeg-5 core also needs
`apt-get install libavdevice59` (scripts/setup.sh does not install it; only this benchmark uses it).
"""

import json
import os
import sys
import tempfile
import time

import av
import numpy as np
from PIL import Image


def frames(n, h=480, w=640):
    y, x = np.mgrid[0:h, 0:w]
    for i in range(n):
        img = np.stack([(x // 3 + i * 2) % 256, (y // 2 + i) % 256, ((x + y) // 4 + i * 3) % 256], -1).astype(np.uint8)
        r, c = (i * 4) % (h - 80), (i * 6) % (w - 80)
        img[r : r + 80, c : c + 80] = [230, 60, 40]
        yield img


def main():
    out = sys.argv[1]
    n = int(sys.argv[2]) if len(sys.argv) > 2 else 400
    os.makedirs(out, exist_ok=True)
    path = os.path.join(out, "episode.mp4")
    if not os.path.exists(path):
        from lerobot.datasets.video_utils import encode_video_frames

        with tempfile.TemporaryDirectory() as d:
            for i, img in enumerate(frames(n)):
                Image.fromarray(img).save(os.path.join(d, f"frame-{i:06d}.png"))
            t0 = time.perf_counter()
            encode_video_frames(d, path, fps=30)
            print(json.dumps({"encoder": "LeRobot encode_video_frames (PyAV libsvtav1)", "frames": n, "fps": n / (time.perf_counter() - t0)}))
    # Each frame dropped after conversion, or the episode kept in memory; then one thread (the
    # per-core speed of the bundled libdav1d, to compare with ours on one decoder).
    for keep, one_thread in ((False, False), (True, False), (False, True)):
        results = []
        for _ in range(5):
            t0 = time.perf_counter()
            with av.open(path) as c:
                s = c.streams.video[0]
                if one_thread:
                    s.thread_type, s.thread_count = "NONE", 1
                kept = []
                for f in c.decode(s):
                    a = f.to_ndarray(format="rgb24")
                    if keep:
                        kept.append(a)
                k = len(kept) if keep else s.frames
            results.append(k / (time.perf_counter() - t0))
            del kept
        print(json.dumps({"decoder": f"PyAV {av.__version__} ({s.codec_context.name})", "episode_in_memory": keep, "one_thread": one_thread, "frames": k, "fps_median": float(np.median(results)), "fps_all": results}))
    try:
        from torchcodec.decoders import VideoDecoder

        results = []
        for _ in range(5):
            t0 = time.perf_counter()
            dec = VideoDecoder(path, device="cpu")
            batch = dec.get_frames_played_at([i / 30 for i in range(k)])
            results.append(len(batch.data) / (time.perf_counter() - t0))
        print(json.dumps({"decoder": "torchcodec", "frames": k, "fps_median": float(np.median(results)), "fps_all": results}))
    except Exception as e:  # torchcodec needs a system FFmpeg it supports
        print(json.dumps({"decoder": "torchcodec", "error": str(e).splitlines()[0]}))


if __name__ == "__main__":
    main()
