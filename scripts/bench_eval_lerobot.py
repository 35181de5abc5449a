"""Policy-in-the-loop evaluation throughput of LeRobot 0.4.4 (`lerobot-eval`'s loop) on gym-aloha,
with one of our trained ACT runs loaded into LeRobot's ACTPolicy, for BENCHMARKS.md (not a test).

    .venv-lerobot/bin/python scripts/bench_eval_lerobot.py POLICY_RUN [--rollouts 50] [--batch-size 50] [--out FILE]

The loop is LeRobot's own `lerobot.scripts.lerobot_eval.eval_policy` with the pre/post processors
`make_pre_post_processors` builds, on the vector env `make_env` builds (`SyncVectorEnv`,
autoreset SAME_STEP, gym-aloha's `AlohaTransferCube-v0`, 400 steps), as `lerobot-eval` runs it
(defaults: 50 episodes, batch 50, synchronous envs). gym-aloha renders three cameras at
640×480 every step (top, angle, front_close: its task's observation) whatever the policy needs,
so camera policies see the top one shrunk to their training size (a wrapper), and a state
policy (joints + object pose; LeRobot's ACT refuses joints alone) gets the object pose, which
gym-aloha computes but drops, added by another wrapper.
Execution as our `eval`'s default: temporal ensembling, coefficient 0.01, one query per step.
"""

import argparse
import json
import os
import sys
import time
from pathlib import Path

import gymnasium as gym
import numpy as np
import torch
from PIL import Image

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from lerobot_act import build_act, dataset_stats  # noqa: E402

from lerobot.envs.configs import AlohaEnv  # noqa: E402
from lerobot.envs.factory import make_env_pre_post_processors  # noqa: E402
from lerobot.policies.factory import make_pre_post_processors  # noqa: E402
from lerobot.scripts.lerobot_eval import eval_policy  # noqa: E402


class WithEnvState(gym.ObservationWrapper):
    """gym-aloha computes the object pose (its task's `env_state`, qpos[16:]) but does not return
    it; LeRobot's ACT needs it or a camera, and our state policies observe it."""

    def __init__(self, env):
        super().__init__(env)
        box = gym.spaces.Box(-np.inf, np.inf, (7,), np.float64)
        self.observation_space = gym.spaces.Dict({**env.observation_space.spaces, "environment_state": box})

    def observation(self, obs):
        return {**obs, "environment_state": self.unwrapped._env.physics.data.qpos[16:].copy()}


class Downsized(gym.ObservationWrapper):
    """gym-aloha renders its cameras at 640×480 whatever size is asked (its task hard-codes it);
    our camera policies see the size they were trained on, so the top camera is shrunk to it
    (PIL's box filter, an area average)."""

    def __init__(self, env, height, width):
        super().__init__(env)
        self.size = (width, height)
        top = gym.spaces.Box(0, 255, (height, width, 3), np.uint8)
        self.observation_space = gym.spaces.Dict({**env.observation_space.spaces, "pixels": gym.spaces.Dict({"top": top})})

    def observation(self, obs):
        top = Image.fromarray(obs["pixels"]["top"]).resize(self.size, Image.BOX)
        return {**obs, "pixels": {"top": np.asarray(top)}}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("policy")
    ap.add_argument("--checkpoint", default="last")
    ap.add_argument("--rollouts", type=int, default=50)
    ap.add_argument("--batch-size", type=int, default=50)
    ap.add_argument("--seed", type=int, default=1000)
    ap.add_argument("--out")
    a = ap.parse_args()
    torch.set_num_threads(os.cpu_count() or 1)
    policy, cfg, norm = build_act(a.policy, a.checkpoint, n_action_steps=1, temporal_ensemble_coeff=0.01)
    pre, post = make_pre_post_processors(cfg, dataset_stats=dataset_stats(cfg, norm))
    image = cfg.input_features.get("observation.images.top")
    env_cfg = AlohaEnv(task="AlohaTransferCube-v0")
    env_pre, env_post = make_env_pre_post_processors(env_cfg, cfg)
    import gym_aloha  # noqa: F401  (registers the gym ids, as make_env does)

    def make_one():
        env = gym.make(env_cfg.gym_id, disable_env_checker=env_cfg.disable_env_checker, **env_cfg.gym_kwargs)
        if image:
            env = Downsized(env, image.shape[1], image.shape[2])
        if "observation.environment_state" in cfg.input_features:
            env = WithEnvState(env)
        return env

    env = gym.vector.SyncVectorEnv(
        [make_one for _ in range(a.batch_size)],
        autoreset_mode=gym.vector.AutoresetMode.SAME_STEP,
    )
    # Count the vector env's steps: every env steps until the batch's last one is done.
    steps, step = [0], env.step

    def counted(action):
        steps[0] += 1
        return step(action)

    env.step = counted
    t0 = time.perf_counter()
    with torch.no_grad():
        info = eval_policy(env, policy, env_pre, env_post, pre, post, n_episodes=a.rollouts, start_seed=a.seed)
    wall = time.perf_counter() - t0
    env.close()
    agg = info["aggregated"]
    result = {
        "implementation": "lerobot 0.4.4 eval_policy on gym-aloha",
        "torch": torch.__version__,
        "threads": torch.get_num_threads(),
        "policy": str(Path(a.policy)),
        "checkpoint": a.checkpoint,
        "camera": f"{image.shape[2]}x{image.shape[1]}" if image else None,
        "rollouts": a.rollouts,
        "batch_size": a.batch_size,
        "wall_s": wall,
        "rollouts_per_s": a.rollouts / wall,
        "env_steps": steps[0] * a.batch_size,
        "env_steps_per_s": steps[0] * a.batch_size / wall,
        "success": agg["pc_success"] / 100,
    }
    print(json.dumps(result, indent=2))
    if a.out:
        Path(a.out).write_text(json.dumps(result, indent=2) + "\n")


if __name__ == "__main__":
    main()
