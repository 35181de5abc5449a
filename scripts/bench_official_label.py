"""The official DemoSpeedup labelling loop, re-created in PyTorch for comparison only (not a test).

Follows `aloha/act/imitate_episodes.py::label_entropy` (shared/reference/official-code.md §2.1):
one frame at a time, the proxy decodes N latents z ~ N(0, I) for that frame's observation
(`DETRVAE.get_samples`), the chunk goes into the temporal buffers, and the frame's pooled samples
get the KDE entropy — here with the *same weights* as our proxy: its `model.safetensors` loads into
LeRobot's ACTPolicy unchanged (the names are LeRobot's).

    .venv-lerobot/bin/python scripts/bench_official_label.py PROXY_RUN DATASET [--episodes E] [--samples 10]

Prints frames/s of sampling + entropy; compare with `demospeedup label`'s metrics.json
(`label.frames_per_second`) on the same machine.
"""

import argparse
import os
import time

import h5py
import torch

from bench_official_entropy import kde_entropy
from lerobot_act import build_act


def get_samples(model, cfg, state, env, n):
    """`DETRVAE.get_samples`: the prior's n latents decoded for one observation -> (n, K, A)."""
    z = torch.randn(n, cfg.latent_dim)
    tokens = [model.encoder_latent_input_proj(z), model.encoder_robot_state_input_proj(state.expand(n, -1))]
    if env is not None:
        tokens.append(model.encoder_env_state_input_proj(env.expand(n, -1)))
    pos = model.encoder_1d_feature_pos_embed.weight.unsqueeze(1)
    mem = model.encoder(torch.stack(tokens, 0), pos_embed=pos)
    dec_in = torch.zeros((cfg.chunk_size, n, cfg.dim_model))
    out = model.decoder(dec_in, mem, encoder_pos_embed=pos, decoder_pos_embed=model.decoder_pos_embed.weight.unsqueeze(1))
    return model.action_head(out.transpose(0, 1))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("proxy")
    ap.add_argument("dataset")
    ap.add_argument("--episodes", type=int, default=None)
    ap.add_argument("--samples", type=int, default=10)
    a = ap.parse_args()
    torch.set_num_threads(os.cpu_count() or 1)
    torch.manual_seed(2)
    policy, cfg, norm = build_act(a.proxy)
    model = policy.model
    sm, ss = torch.tensor(norm["state"]["mean"]), torch.tensor(norm["state"]["scale"])
    env_norm = norm.get("env_state")
    files = sorted(f for f in os.listdir(a.dataset) if f.startswith("episode_") and f.endswith(".hdf5"))
    files.sort(key=lambda f: int(f[len("episode_"):-5]))
    if a.episodes:
        files = files[:a.episodes]
    frames, secs = 0, 0.0
    k = cfg.chunk_size
    for f in files:
        with h5py.File(os.path.join(a.dataset, f), "r") as h:
            qpos = torch.from_numpy(h["/observations/qpos"][()]).float()
            env = torch.from_numpy(h["/observations/env_state"][()]).float() if env_norm else None
        t_len, n = qpos.shape[0], a.samples
        t0 = time.perf_counter()
        with torch.no_grad():
            buf = torch.zeros((t_len, t_len + k, n, 14))
            filled = torch.zeros((t_len, t_len + k), dtype=torch.bool)
            for t in range(t_len):
                st = ((qpos[t] - sm) / ss).unsqueeze(0)
                en = None
                if env is not None:
                    en = ((env[t] - torch.tensor(env_norm["mean"])) / torch.tensor(env_norm["scale"])).unsqueeze(0)
                s = get_samples(model, cfg, st, en, n)  # (n, K, A)
                buf[t, t:t + k] = s.permute(1, 0, 2)
                filled[t, t:t + k] = True
                rows = filled[:, t].nonzero().flatten()
                kde_entropy(buf[rows, t].reshape(-1, 14))
        secs += time.perf_counter() - t0
        frames += t_len
    print(f"official one-frame loop (torch {torch.__version__}, {torch.get_num_threads()} threads): {len(files)} episodes, "
          f"{frames} frames, N = {a.samples}, K = {k}: {secs:.1f} s, {frames / secs:.1f} frames/s")


if __name__ == "__main__":
    main()
