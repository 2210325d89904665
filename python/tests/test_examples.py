"""The SB3 example: SAC trained briefly on the Gymnasium environment, then served live through
the four processes, where it proposes what it proposes in the environment."""

import os

import gymnasium as gym
import numpy as np

from conftest import EXAMPLES, load_example


def test_sb3_sac_trains_on_the_env_and_serves_in_the_cosimulation(cosim, tmp_path):
    model = str(tmp_path / "sac.zip")
    load_example("sac_train.py").train(steps=300, out=model)
    assert os.path.getsize(model) < 1_000_000

    summary, trace, stderr = cosim(["--days", "2", "--agent", f"python:{os.path.join(EXAMPLES, 'sac_agent.py')}"], env={"SA2CO_SB3_MODEL": model}).finish()
    assert summary["steps"] == 48 and summary["refused_commands"] == 0
    assert "sa2co.agent:" not in stderr, stderr

    # The same policy in the environment (test period, exact guard, verified: what `sa2co run`
    # runs) gives the same trajectory: what the agent proposed went through the same rule.
    agent = load_example("sac_agent.py")
    os.environ["SA2CO_SB3_MODEL"] = model
    a = agent.Agent()
    env = gym.make("sa2co/ieee33-v0", period="test", action="power")
    obs, _ = env.reset(seed=0)
    lay = env.unwrapped.obs_layout

    class Ctx:
        layout = lay

    for i in range(48):
        obs, _, _, _, info = env.step(a.act(obs, Ctx))
        row = trace[i]
        assert row["source"] == info["source"], f"step {i}"
        assert float(row["cost_gbp"]) == info["cost"], f"step {i}"
        assert [float(row[f"soe_{k + 1}"]) for k in range(4)] == info["soe"].tolist(), f"step {i}"
