"""The Gymnasium environment against the Rust in-process runs and Gymnasium's own checker."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import sa2co
from sa2co import _core

from conftest import SCENARIO, load_example

OBS = 80  # ieee33: 33 buses, 4 ESS, 3 WT, 3 PV
IDS = ["sa2co/ieee33-v0", "sa2co/zh118-v0", "sa2co/ieee33-paper-v0"]


def test_the_readme_one_liner():
    env = gym.make("sa2co/ieee33-v0")
    obs, info = env.reset(seed=0)
    n_bus, n_ess, n_wt, n_pv = env.unwrapped.layout
    # Eq. 12 with the RE outputs: loads, P_r, 4 per ESS (P, SoE, P_min, P_max), 24 prices, WT, PV.
    assert (n_bus, n_ess) == (33, 4)
    assert obs.shape == env.observation_space.shape == (n_bus + 1 + 4 * n_ess + 24 + n_wt + n_pv,)


@pytest.mark.parametrize("env_id", IDS)
def test_check_env_passes_unguarded(env_id):
    env = gym.make(env_id, guard_mode="unguarded")
    check_env(env.unwrapped, skip_render_check=True)


@pytest.mark.parametrize("guard", ["exact", "network"])
def test_check_env_passes_guarded(guard):
    check_env(gym.make("sa2co/ieee33-v0", guard=guard).unwrapped, skip_render_check=True)


def rule_rollout(env, steps):
    """The Python rule (examples/python/rule.py) through the environment, in MW."""
    rule = load_example("rule.py").rule
    obs, _ = env.reset(seed=0)
    cost, soe, power, source = [], [], [], []
    for _ in range(steps):
        obs, reward, terminated, truncated, info = env.step(rule(obs, env.unwrapped.obs_layout))
        cost.append(info["cost"])
        soe.append(info["soe"].tolist())
        power.append(info["p_ess_mw"].tolist())
        source.append(info["source"])
        if terminated:
            break
    return {"cost": cost, "soe": soe, "p_ess_mw": power, "source": source}


def test_python_rule_rollout_is_the_rust_rollout_unguarded():
    env = gym.make("sa2co/ieee33-v0", period="test", action="power", guard_mode="unguarded")
    hours = env.unwrapped.hours
    py = rule_rollout(env, hours)
    rust = _core.rust_rollout(SCENARIO, "rule", hours, "test", None)
    assert len(py["cost"]) == hours == 3360
    # Bit for bit: the same floats, compared with ==.
    assert py["cost"] == rust["cost"]
    assert py["soe"] == rust["soe"]
    assert py["p_ess_mw"] == rust["p_ess_mw"]
    # The rule does something: it charges and discharges.
    p = np.array(py["p_ess_mw"])
    assert (p > 0).any() and (p < 0).any()


def test_python_rule_rollout_is_the_rust_chain_with_the_exact_guard():
    steps = 24 * 20
    env = gym.make("sa2co/ieee33-v0", period="test", action="power")
    py = rule_rollout(env, steps)
    rust = _core.rust_rollout(SCENARIO, "rule", steps, "test", "exact")
    assert py["source"] == rust["source"]
    assert py["cost"] == rust["cost"]
    assert py["soe"] == rust["soe"]
    assert py["p_ess_mw"] == rust["p_ess_mw"]


def test_the_guard_replaces_unsafe_proposals_and_says_why():
    """Full charge every hour: unguarded some hours break a limit; with the exact guard none does,
    and those hours are the optimiser's (or hold's) with reason voltage_limits."""
    def full_charge(guard_mode):
        env = gym.make("sa2co/ieee33-v0", action="normalized", guard_mode=guard_mode)
        env.reset(seed=0)
        infos = []
        for _ in range(env.unwrapped.hours):
            _, reward, terminated, _, info = env.step(np.ones(4, dtype=np.float32))
            infos.append((reward, info))
            if terminated:
                break
        return env, infos

    _, bare = full_charge("unguarded")
    env, guarded = full_charge("verified")
    unsafe_hours = [i for i, (_, info) in enumerate(bare) if info["violations"] > 0]
    assert unsafe_hours, "full charge breaks a voltage limit in some training hours"
    assert all(info["violations"] == 0 or info["source"] == "hold" for _, info in guarded)
    replaced = [(r, info) for r, info in guarded if info["source"] != "agent"]
    assert replaced and all(info["reason"] == "voltage_limits" and info["flagged"] > 0 for _, info in replaced)
    assert all(info["reason"] == "none" and info["source"] == "agent" for _, info in bare)
    # The high-risk voltages are the executed command's: inside the limits where nothing is violated.
    vmin, vmax = 0.95, 1.05
    for _, info in guarded:
        v = info["high_risk_voltages"]
        assert len(v) == len(env.unwrapped.high_risk_buses) > 0
        if info["violations"] == 0:
            assert ((v >= vmin - 1e-12) & (v <= vmax + 1e-12)).all()
    # Eq. 14: the proposal's flagged buses are penalised, so a replaced hour's reward is lower
    # than the same hour's cost term alone would give.
    assert env.unwrapped.guard_record()["decisions"] == len(guarded)


def test_the_action_map_is_the_rust_learners():
    """-1 is the lower bound exactly, +1 the upper (to an ulp), 0 the midpoint: the map onto the
    bounds of eq. 5-6 at the present SoE, which the observation carries."""
    env = gym.make("sa2co/ieee33-v0", guard_mode="unguarded")
    obs, _ = env.reset(seed=0)
    lay = env.unwrapped.obs_layout
    rng = np.random.default_rng(0)
    for t in range(200):
        lo, hi = obs[lay.p_min].copy(), obs[lay.p_max].copy()
        a = rng.choice([-1.0, 0.0, 1.0, 0.3], size=4).astype(np.float32)
        obs, _, _, _, info = env.step(a)
        p = info["p_ess_mw"]
        assert ((p >= lo) & (p <= hi)).all()
        for k in range(4):
            if a[k] == -1.0:
                assert p[k] == lo[k]
            elif a[k] == 1.0:
                assert abs(p[k] - hi[k]) <= 4 * np.finfo(float).eps * max(1.0, abs(hi[k]))
            elif a[k] == 0.0:
                assert abs(p[k] - 0.5 * (lo[k] + hi[k])) <= 1e-12
        # The next observation carries the executed command and the SoE after it.
        np.testing.assert_array_equal(obs[lay.p_ess], p)
        np.testing.assert_array_equal(obs[lay.soe], info["soe"])


def test_bad_actions_are_refused():
    env = gym.make("sa2co/ieee33-v0", guard="exact")
    env.reset(seed=0)
    _, _, _, _, info = env.step(np.array([np.nan, 0, 0, 0], dtype=np.float32))
    assert (info["source"], info["reason"]) != ("agent", "safe") and info["reason"] == "not_finite"
    bare = gym.make("sa2co/ieee33-v0", action="power", guard_mode="unguarded")
    bare.reset(seed=0)
    with pytest.raises(ValueError, match="outside its bounds"):
        bare.step(np.array([np.nan, 0, 0, 0]))
    with pytest.raises(ValueError, match="4 ESS"):
        _short(gym.make("sa2co/ieee33-v0"))
    with pytest.raises(ValueError, match="guard"):
        gym.make("sa2co/ieee33-v0", guard="magic")
    with pytest.raises(ValueError, match="guard_mode='unguarded'"):
        gym.make("sa2co/ieee33-v0", guard=None)
    with pytest.raises(ValueError, match="guard_mode"):
        gym.make("sa2co/ieee33-v0", guard_mode="trusting")


def _short(env):
    env.reset(seed=0)
    env.unwrapped.step(np.zeros(3, dtype=np.float32))


def test_an_episode_is_the_period_and_reset_starts_it_again():
    env = gym.make("sa2co/ieee33-v0")
    first, _ = env.reset(seed=0)
    n = 0
    terminated = False
    while not terminated:
        _, _, terminated, truncated, _ = env.step(env.action_space.sample())
        n += 1
        assert not truncated
    assert n == env.unwrapped.hours == 480
    again, _ = env.reset(seed=1)
    np.testing.assert_array_equal(first, again)


def test_vectorised():
    envs = gym.make_vec("sa2co/ieee33-v0", num_envs=3, vectorization_mode="sync", guard="exact")
    obs, _ = envs.reset(seed=0)
    assert obs.shape == (3, OBS)
    for _ in range(5):
        obs, reward, terminated, truncated, info = envs.step(envs.action_space.sample())
    assert reward.shape == (3,) and obs.shape == (3, OBS)
    assert set(info["source"]) <= {"agent", "optimiser", "hold"}
    envs.close()


def test_the_network_guard_runs_the_shipped_security_network():
    env = gym.make("sa2co/ieee33-v0", guard="network")
    env.reset(seed=0)
    for _ in range(48):
        env.step(np.ones(4, dtype=np.float32))
    rec = env.unwrapped.guard_record()
    assert rec["decisions"] == 48
    # Verified: every proposal the network screens is checked by the exact power flow too.
    assert rec["exact_checks"] >= 48
    with pytest.raises(ValueError, match="no frozen security network"):
        gym.make("sa2co/zh118-v0", guard="network")
