"""The price rule (sa2co-agent's `rule`) written in Python: charge every ESS at its full bound when
the present price is below the mean of the 24-h look-ahead by more than the margin, discharge at
the full bound when above it, idle in between.

In the co-simulation:   sa2co run --scenario scenarios/ieee33.toml --agent python:examples/python/rule.py
In the Gymnasium env:   gym.make("sa2co/ieee33-v0", action="power"), proposing rule(obs, env.unwrapped.obs_layout)
"""

import numpy as np

#: GBP/MWh, sa2co_agent::policy::DEFAULT_MARGIN_GBP_PER_MWH.
MARGIN = 3.0


def rule(obs, layout, margin=MARGIN):
    prices = obs[layout.prices]
    # Summed left to right, as the Rust rule does, so the two agree bit for bit.
    total = 0.0
    for p in prices.tolist():
        total += p
    mean = total / len(prices)
    now = prices[0]
    if now < mean - margin:
        return obs[layout.p_max].copy()
    if now > mean + margin:
        return obs[layout.p_min].copy()
    return np.zeros(layout.n_ess)


def act(observation, context):
    return rule(observation, context.layout)
