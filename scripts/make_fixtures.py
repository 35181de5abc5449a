"""Regenerates the committed golden fixtures under fixtures/ with the reference Python libraries.

    scripts/setup-fixtures-env.sh        # once: a venv with the pinned reference packages
    .venv-fixtures/bin/python scripts/make_fixtures.py

Writes:
  fixtures/hdbscan_golden.json   points (z-time, z-entropy) and hdbscan 0.8.x labels ('best', 'generic', 'prims_kdtree')
  fixtures/iforest_golden.json   entropy series and scikit-learn IsolationForest(contamination=0.1) flags for 5 seeds
  fixtures/act_hdf5/             ACT/ALOHA episodes written by h5py (raw images, and the compressed-JPEG variant)
  fixtures/robomimic.hdf5        a robomimic file written by h5py
  fixtures/lerobot_v30/          a LeRobot v3.0 dataset written by pyarrow the way LeRobot lays it out
  fixtures/lerobot_v21/          a LeRobot v2.1 dataset
Everything is seeded: running it twice gives the same numbers.
"""

import io
import json
import os
import shutil

import h5py
import hdbscan
import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import sklearn
from PIL import Image
from sklearn.ensemble import IsolationForest

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "fixtures")


def zscore(v):
    v = np.asarray(v, dtype=np.float64)
    return (v - v.mean()) / v.std()


def entropy_series(kind, rng):
    t = int(rng.integers(200, 601))
    x = np.arange(t)
    if kind == "piecewise":
        h = np.full(t, 3.0)
        for _ in range(rng.integers(2, 5)):
            a = int(rng.integers(0, t - 40))
            h[a:a + int(rng.integers(20, 80))] = 0.5
        h += rng.normal(0, 0.15, t)
    elif kind == "smooth":
        h = np.sin(x / rng.uniform(20, 60)) + 0.3 * np.sin(x / 7.0) + rng.normal(0, 0.05, t)
    elif kind == "spikes":
        h = np.full(t, 2.0) + rng.normal(0, 0.1, t)
        a = int(rng.integers(0, t - 60))
        h[a:a + 50] = 0.3 + rng.normal(0, 0.05, 50)
        idx = rng.choice(t, size=6, replace=False)
        h[idx] += rng.choice([-4, 4], size=6)
    elif kind == "ties":
        h = np.round(np.full(t, 2.0) + rng.normal(0, 0.3, t), 1)
        a = int(rng.integers(0, t - 60))
        h[a:a + 60] = 0.0
    elif kind == "separated":
        # Plateaus far apart in entropy: clusters with wide gaps, where ties cannot move a point.
        levels = rng.permutation([0.0, 4.0, 8.0, 12.0])
        h = np.repeat(levels, int(np.ceil(t / 4)))[:t] + rng.normal(0, 0.05, t)
    else:  # random
        h = rng.normal(0, 1, t)
    return h


def hdbscan_cases():
    rng = np.random.default_rng(20250101)
    cases = []
    kinds = ["piecewise"] * 10 + ["smooth"] * 8 + ["spikes"] * 8 + ["ties"] * 5 + ["random"] * 3 + ["separated"] * 6
    for i, kind in enumerate(kinds):
        h = entropy_series(kind, rng)
        X = np.stack([zscore(np.arange(len(h))), zscore(h)], axis=1)
        labels = {}
        for algo in ["best", "generic", "prims_kdtree"]:
            labels[algo] = hdbscan.HDBSCAN(min_cluster_size=5, algorithm=algo).fit(X).labels_.tolist()
        mst = hdbscan.HDBSCAN(min_cluster_size=5, algorithm="generic", gen_min_span_tree=True).fit(X).minimum_spanning_tree_.to_numpy()
        w = np.sort(mst[:, 2])
        tied_edges = int(np.sum(np.isclose(w[1:], w[:-1], rtol=1e-12, atol=0.0)))
        cases.append({"name": f"{kind}_{i}", "points": X.tolist(), "labels": labels, "tied_mst_edges": tied_edges})
    return cases


def iforest_cases():
    rng = np.random.default_rng(7)
    cases = []
    for i in range(6):
        t = int(rng.integers(150, 500))
        h = np.sin(np.arange(t) / 25.0) + rng.normal(0, 0.1, t)
        spikes = sorted(rng.choice(t, size=5, replace=False).tolist())
        h[spikes] += rng.choice([-5.0, 5.0], size=5)
        e = zscore(h)
        flags = {}
        for seed in range(5):
            f = IsolationForest(contamination=0.1, random_state=seed).fit_predict(e.reshape(-1, 1))
            flags[str(seed)] = (f == -1).tolist()
        cases.append({"name": f"series_{i}", "entropy": e.tolist(), "spikes": spikes, "flags": flags})
    return cases


def act_episode(path, t, rng, compress, cams=("top",), h=6, w=8):
    qpos = rng.normal(0, 1, (t, 14)).astype(np.float32)
    qvel = rng.normal(0, 1, (t, 14)).astype(np.float32)
    action = rng.normal(0, 1, (t, 14)).astype(np.float32)
    images = {c: rng.integers(0, 256, (t, h, w, 3), dtype=np.uint8) for c in cams}
    with h5py.File(path, "w") as f:
        f.attrs["sim"] = True
        obs = f.create_group("observations")
        obs.create_dataset("qpos", data=qpos)
        obs.create_dataset("qvel", data=qvel)
        f.create_dataset("action", data=action)
        img = obs.create_group("images")
        if compress:
            f.attrs["compress"] = True
            lens = np.zeros((len(cams), t), dtype=np.int64)
            for ci, c in enumerate(cams):
                encoded = []
                for k in range(t):
                    buf = io.BytesIO()
                    Image.fromarray(images[c][k]).save(buf, format="JPEG", quality=95)
                    encoded.append(np.frombuffer(buf.getvalue(), dtype=np.uint8))
                    lens[ci, k] = len(encoded[-1])
                padded = np.zeros((t, max(lens[ci])), dtype=np.uint8)
                for k, e in enumerate(encoded):
                    padded[k, :len(e)] = e
                img.create_dataset(c, data=padded, chunks=(1, padded.shape[1]))
                # Decoded reference pixels for the test (JPEG is lossy).
                images[c] = np.stack([np.asarray(Image.open(io.BytesIO(e.tobytes())).convert("RGB")) for e in encoded])
            f.create_dataset("compress_len", data=lens)
        else:
            for c in cams:
                img.create_dataset(c, data=images[c], chunks=(1, h, w, 3))
    return {"qpos": qpos, "qvel": qvel, "action": action, "images": images}


def write_act(rng):
    out = os.path.join(ROOT, "act_hdf5")
    shutil.rmtree(out, ignore_errors=True)
    os.makedirs(out)
    summary = {}
    for i, t in enumerate([12, 15]):
        ep = act_episode(os.path.join(out, f"episode_{i}.hdf5"), t, rng, compress=False)
        summary[f"episode_{i}"] = {"qpos_00": float(ep["qpos"][0, 0]), "action_sum": float(ep["action"].astype(np.float64).sum()),
                                   "top_pixel_3_2_1_0": int(ep["images"]["top"][3, 2, 1, 0])}
    comp = os.path.join(ROOT, "act_hdf5_compressed")
    shutil.rmtree(comp, ignore_errors=True)
    os.makedirs(comp)
    ep = act_episode(os.path.join(comp, "episode_0.hdf5"), 10, rng, compress=True)
    summary["compressed_episode_0"] = {"action_sum": float(ep["action"].astype(np.float64).sum()),
                                       "top_frame_4": ep["images"]["top"][4].astype(int).tolist()}
    with open(os.path.join(ROOT, "act_hdf5_expected.json"), "w") as f:
        json.dump(summary, f, indent=1)


def write_robomimic(rng):
    path = os.path.join(ROOT, "robomimic.hdf5")
    expected = {}
    with h5py.File(path, "w") as f:
        data = f.create_group("data")
        data.attrs["total"] = 2 * 9 + 0
        data.attrs["env_args"] = json.dumps({"env_name": "Lift", "env_type": 1, "env_kwargs": {"control_freq": 20}})
        for i, t in enumerate([9, 9]):
            d = data.create_group(f"demo_{i}")
            d.attrs["num_samples"] = t
            d.create_dataset("states", data=rng.normal(0, 1, (t, 32)))
            actions = rng.uniform(-1, 1, (t, 7))
            d.create_dataset("actions", data=actions)
            d.create_dataset("rewards", data=np.zeros(t))
            d.create_dataset("dones", data=np.zeros(t, dtype=np.int64))
            o = d.create_group("obs")
            eef = rng.normal(0, 1, (t, 3))
            grip = rng.normal(0, 1, (t, 2))
            o.create_dataset("robot0_eef_pos", data=eef)
            o.create_dataset("robot0_gripper_qpos", data=grip)
            o.create_dataset("agentview_image", data=rng.integers(0, 256, (t, 4, 4, 3), dtype=np.uint8))
            expected[f"demo_{i}"] = {"action_sum": float(actions.sum()), "eef_0": eef[0].tolist(), "grip_0": grip[0].tolist()}
    with open(os.path.join(ROOT, "robomimic_expected.json"), "w") as f:
        json.dump(expected, f, indent=1)


def lerobot_features(state_dim, action_dim):
    return {
        "observation.state": {"dtype": "float32", "shape": [state_dim], "names": [f"s{i}" for i in range(state_dim)]},
        "action": {"dtype": "float32", "shape": [action_dim], "names": [f"a{i}" for i in range(action_dim)]},
        "observation.images.top": {"dtype": "video", "shape": [480, 640, 3], "names": ["height", "width", "channels"],
                                   "info": {"video.height": 480, "video.width": 640, "video.codec": "av1", "video.pix_fmt": "yuv420p",
                                            "video.is_depth_map": False, "video.fps": 50, "video.channels": 3, "has_audio": False}},
        "timestamp": {"dtype": "float32", "shape": [1], "names": None},
        "frame_index": {"dtype": "int64", "shape": [1], "names": None},
        "episode_index": {"dtype": "int64", "shape": [1], "names": None},
        "index": {"dtype": "int64", "shape": [1], "names": None},
        "task_index": {"dtype": "int64", "shape": [1], "names": None},
    }


def frame_table(lengths, fps, state_dim, action_dim, rng):
    cols = {k: [] for k in ["observation.state", "action", "timestamp", "frame_index", "episode_index", "index", "task_index"]}
    g = 0
    for e, t in enumerate(lengths):
        for k in range(t):
            cols["observation.state"].append(rng.normal(0, 1, state_dim).astype(np.float32).tolist())
            cols["action"].append(rng.normal(0, 1, action_dim).astype(np.float32).tolist())
            cols["timestamp"].append(np.float32(k / fps))
            cols["frame_index"].append(k)
            cols["episode_index"].append(e)
            cols["index"].append(g)
            cols["task_index"].append(0)
            g += 1
    schema = pa.schema([
        ("observation.state", pa.list_(pa.float32(), state_dim)),
        ("action", pa.list_(pa.float32(), action_dim)),
        ("timestamp", pa.float32()), ("frame_index", pa.int64()), ("episode_index", pa.int64()),
        ("index", pa.int64()), ("task_index", pa.int64()),
    ])
    return pa.table(cols, schema=schema)


def write_lerobot_v30(rng):
    out = os.path.join(ROOT, "lerobot_v30")
    shutil.rmtree(out, ignore_errors=True)
    fps, lengths, sd, ad = 50, [7, 9], 14, 14
    table = frame_table(lengths, fps, sd, ad, rng)
    os.makedirs(os.path.join(out, "data", "chunk-000"))
    pq.write_table(table, os.path.join(out, "data", "chunk-000", "file-000.parquet"))
    os.makedirs(os.path.join(out, "meta", "episodes", "chunk-000"))
    starts = np.cumsum([0] + lengths[:-1]).tolist()
    ep = pa.table({
        "episode_index": pa.array([0, 1], pa.int64()),
        "tasks": pa.array([["transfer the cube"], ["transfer the cube"]], pa.list_(pa.string())),
        "length": pa.array(lengths, pa.int64()),
        "data/chunk_index": pa.array([0, 0], pa.int64()), "data/file_index": pa.array([0, 0], pa.int64()),
        "dataset_from_index": pa.array(starts, pa.int64()),
        "dataset_to_index": pa.array([s + l for s, l in zip(starts, lengths)], pa.int64()),
        "videos/observation.images.top/chunk_index": pa.array([0, 0], pa.int64()),
        "videos/observation.images.top/file_index": pa.array([0, 0], pa.int64()),
        "videos/observation.images.top/from_timestamp": pa.array([0.0, lengths[0] / fps]),
        "videos/observation.images.top/to_timestamp": pa.array([lengths[0] / fps, sum(lengths) / fps]),
        "meta/episodes/chunk_index": pa.array([0, 0], pa.int64()), "meta/episodes/file_index": pa.array([0, 0], pa.int64()),
    })
    pq.write_table(ep, os.path.join(out, "meta", "episodes", "chunk-000", "file-000.parquet"))
    pq.write_table(pa.table({"task_index": pa.array([0], pa.int64()), "task": ["transfer the cube"]}),
                   os.path.join(out, "meta", "tasks.parquet"))
    info = {"codebase_version": "v3.0", "robot_type": "aloha", "total_episodes": 2, "total_frames": sum(lengths), "total_tasks": 1,
            "chunks_size": 1000, "data_files_size_in_mb": 100, "video_files_size_in_mb": 200, "fps": fps,
            "splits": {"train": "0:2"}, "data_path": "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet",
            "video_path": "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4",
            "features": lerobot_features(sd, ad)}
    with open(os.path.join(out, "meta", "info.json"), "w") as f:
        json.dump(info, f, indent=4)
    act = np.array(table.column("action").to_pylist(), dtype=np.float64)
    with open(os.path.join(out, "meta", "stats.json"), "w") as f:
        json.dump({"action": {"mean": act.mean(0).tolist(), "std": act.std(0).tolist(), "min": act.min(0).tolist(),
                              "max": act.max(0).tolist(), "count": [len(act)]}}, f)
    with open(os.path.join(ROOT, "lerobot_v30_expected.json"), "w") as f:
        json.dump({"action_sum": float(act.sum()), "state_1_3": table.column("observation.state").to_pylist()[lengths[0] + 3]}, f)


def write_lerobot_v21(rng):
    out = os.path.join(ROOT, "lerobot_v21")
    shutil.rmtree(out, ignore_errors=True)
    fps, lengths, sd, ad = 30, [6, 5], 6, 6
    os.makedirs(os.path.join(out, "data", "chunk-000"))
    os.makedirs(os.path.join(out, "meta"))
    sums = 0.0
    g = 0
    for e, t in enumerate(lengths):
        table = frame_table([t], fps, sd, ad, rng)
        # frame_table numbers from episode 0 / index 0: renumber for this episode.
        table = table.set_column(table.schema.get_field_index("episode_index"), "episode_index", pa.array([e] * t, pa.int64()))
        table = table.set_column(table.schema.get_field_index("index"), "index", pa.array(list(range(g, g + t)), pa.int64()))
        g += t
        sums += float(np.array(table.column("action").to_pylist(), dtype=np.float64).sum())
        pq.write_table(table, os.path.join(out, "data", "chunk-000", f"episode_{e:06d}.parquet"))
    feats = lerobot_features(sd, ad)
    del feats["observation.images.top"]
    info = {"codebase_version": "v2.1", "robot_type": "so100", "total_episodes": 2, "total_frames": sum(lengths), "total_tasks": 1,
            "total_videos": 0, "total_chunks": 1, "chunks_size": 1000, "fps": fps, "splits": {"train": "0:2"},
            "data_path": "data/chunk-{episode_chunk:03d}/episode_{episode_index:06d}.parquet",
            "video_path": "videos/chunk-{episode_chunk:03d}/{video_key}/episode_{episode_index:06d}.mp4", "features": feats}
    with open(os.path.join(out, "meta", "info.json"), "w") as f:
        json.dump(info, f, indent=4)
    with open(os.path.join(out, "meta", "episodes.jsonl"), "w") as f:
        for e, t in enumerate(lengths):
            f.write(json.dumps({"episode_index": e, "tasks": ["pick the cube"], "length": t}) + "\n")
    with open(os.path.join(out, "meta", "tasks.jsonl"), "w") as f:
        f.write(json.dumps({"task_index": 0, "task": "pick the cube"}) + "\n")
    with open(os.path.join(ROOT, "lerobot_v21_expected.json"), "w") as f:
        json.dump({"action_sum": sums}, f)


def main():
    os.makedirs(ROOT, exist_ok=True)
    versions = {"hdbscan": getattr(hdbscan, "__version__", "0.8.44"), "scikit-learn": sklearn.__version__, "numpy": np.__version__,
                "h5py": h5py.__version__, "pyarrow": pa.__version__}
    with open(os.path.join(ROOT, "hdbscan_golden.json"), "w") as f:
        json.dump({"versions": versions, "min_cluster_size": 5, "cases": hdbscan_cases()}, f)
    with open(os.path.join(ROOT, "iforest_golden.json"), "w") as f:
        json.dump({"versions": versions, "contamination": 0.1, "cases": iforest_cases()}, f)
    rng = np.random.default_rng(3)
    write_act(rng)
    write_robomimic(rng)
    write_lerobot_v30(rng)
    write_lerobot_v21(rng)
    print("fixtures written to", os.path.normpath(ROOT))


if __name__ == "__main__":
    main()
