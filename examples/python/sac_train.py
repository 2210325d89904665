"""Trains Stable-Baselines3's SAC briefly on the Gymnasium environment with SA2CO's guard on, and
saves it: `python3 examples/python/sac_train.py [STEPS] [OUT.zip]` (default 2000 steps,
runs/python-sac/sac.zip). Then serve it live through the four processes:

    SA2CO_SB3_MODEL=runs/python-sac/sac.zip \\
        scripts/sa2co run --scenario scenarios/ieee33.toml --agent python:examples/python/sac_agent.py

A few thousand steps teach it little (the Rust learner trains 300 episodes of 480 h); the
example shows the path, not a dispatch worth keeping.
"""

import os
import sys

import gymnasium as gym
from stable_baselines3 import SAC

import sa2co  # noqa: F401  (registers the environments)


def train(steps=2000, out="runs/python-sac/sac.zip", seed=0):
    env = gym.make("sa2co/ieee33-v0", guard="exact")
    model = SAC("MlpPolicy", env, learning_starts=min(500, steps // 2), batch_size=64, buffer_size=max(steps, 1000), train_freq=1, seed=seed, verbose=0, device="cpu", policy_kwargs={"net_arch": [64, 64]})
    model.learn(total_timesteps=steps)
    os.makedirs(os.path.dirname(os.path.abspath(out)), exist_ok=True)
    model.save(out)
    return out


if __name__ == "__main__":
    steps = int(sys.argv[1]) if len(sys.argv) > 1 else 2000
    out = sys.argv[2] if len(sys.argv) > 2 else "runs/python-sac/sac.zip"
    print(train(steps, out))
