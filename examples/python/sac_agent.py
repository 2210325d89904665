"""A Stable-Baselines3 SAC policy as a co-simulation agent: loads the model named by
SA2CO_SB3_MODEL (as `sac_train.py` saves it) and proposes its deterministic action, mapped onto
the present bounds by the Rust learner's own map, exactly as in the Gymnasium environment.

    SA2CO_SB3_MODEL=runs/python-sac/sac.zip \\
        scripts/sa2co run --scenario scenarios/ieee33.toml --agent python:examples/python/sac_agent.py
"""

import os

from stable_baselines3 import SAC


class Agent:
    def __init__(self):
        path = os.environ.get("SA2CO_SB3_MODEL", "runs/python-sac/sac.zip")
        self.model = SAC.load(path, device="cpu")

    def act(self, observation, context):
        action, _ = self.model.predict(observation, deterministic=True)
        return context.layout.action_to_power(observation, action)
