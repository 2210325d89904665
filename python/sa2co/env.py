"""The Gymnasium environment: the Rust learner's dispatch MDP, stepped in process.

Each step is ``sa2co_agent::train::guarded_step``, the step the Rust learner trains with: the
action in [-1, 1] per ESS is mapped affinely onto that ESS's power bounds of eq. 5-6 at the
present SoE (``action_to_power``); the guard decides the command (``Guard::decide``: the
proposal when the assessor passes it, else the optimiser's command when the exact AC power flow
finds it safe, else hold); the grid executes it with an exact AC power flow; the reward is eq. 14
for the executed command's cost, measured from the scenario's baseline, with the penalty on the
buses the *proposal* puts outside the limits as the assessor judged them (unguarded: those the
executed proposal put outside). The observation is eq. 12 (``ObsLayout``), float64.

An episode is the whole period (train: 480 h on ieee33), from its first hour at the scenario's
initial SoE, as the Rust learner's episodes are; the last hour ends it with ``terminated=True``
(the Rust learner stores that transition as terminal too).
"""

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from . import scenario_path


class Sa2coEnv(gym.Env):
    """SA2CO's dispatch MDP.

    Parameters
    ----------
    scenario: ``"ieee33"``, ``"zh118"``, ``"ieee33-paper"`` or a scenario file.
    period: ``"train"`` (the Rust learner's) or ``"test"``.
    The guard is configured as ``sa2co run``'s flags configure it, with the same default
    (verified, exact, cost):

    guard: what assesses proposals: ``"exact"`` (the exact AC power flow), ``"network"`` (the
        frozen security network shipped in ``models/<scenario>-sa2co/security``, or the folder
        ``security``) or a security-network folder.
    guard_mode: ``"verified"`` (the exact power flow checks every command before it executes,
        whatever assessed it), ``"paper"`` (the assessor alone decides, as the Rust learner trains)
        or ``"unguarded"`` (proposals executed as they are, as SAC trains).
    fallback: what the optimiser minimises: ``"project"`` (the safe command closest to the
        proposal) or ``"cost"`` (eq. 26).
    reserve: ``"persistence"`` (energy held for the hours in which the idle feeder was short of
        voltage the day before) or ``"none"``.
    exact_band: with a network, proposals it predicts within this many p.u. of a limit are
        judged by the exact power flow instead (the hybrid guard).
    action: ``"normalized"`` (in [-1, 1], the Rust learner's map) or ``"power"`` (MW, + =
        charging, as a co-simulation agent proposes; unguarded, a power outside its bounds is an
        error, guarded it is refused as ``out_of_bounds``).

    ``info`` of each step: ``source`` (agent / optimiser / hold), ``reason`` (why the proposal was
    or was not executed: safe, voltage_limits, out_of_bounds, not_finite, ...; none unguarded),
    ``hold_reason``, ``cost`` (£ of the hour), ``violations`` (buses outside the limits at the
    executed command, by the exact power flow), ``flagged`` (buses the assessor flagged for the
    proposal), ``high_risk_voltages`` (|V| p.u. of ``high_risk_buses`` at the executed command),
    ``p_ess_mw`` (executed powers), ``soe``, ``hour``.
    """

    metadata = {"render_modes": []}

    def __init__(self, scenario="ieee33", period="train", guard="exact", security=None, guard_mode="verified", fallback="project", reserve="persistence", exact_band=None, action="normalized", render_mode=None):
        from . import _core

        if action not in ("normalized", "power"):
            raise ValueError(f"action={action!r}: expected 'normalized' or 'power'")
        if render_mode is not None:
            raise ValueError("sa2co environments do not render")
        self.render_mode = None
        self.scenario = scenario_path(scenario)
        self.guard = guard
        if guard is None:
            raise ValueError("guard=None: an unguarded environment is guard_mode='unguarded' (guard names what assesses: 'exact', 'network' or a folder)")
        self._grid = _core.Grid(self.scenario, period, guard, guard_mode, fallback, reserve, exact_band, security)
        self._normalized = action == "normalized"
        n, m = self._grid.n_ess, self._grid.obs_len
        self.high_risk_buses = np.array(self._grid.risk_buses, dtype=np.int64)
        self._r = len(self.high_risk_buses)
        self._n, self._m, self._x = n, m, 2 * n + self._r
        self.observation_space = spaces.Box(-np.inf, np.inf, shape=(m,), dtype=np.float64)
        if self._normalized:
            self.action_space = spaces.Box(-1.0, 1.0, shape=(n,), dtype=np.float32)
        else:
            p = np.array(self._grid.p_max, dtype=np.float64)
            self.action_space = spaces.Box(-p, p, dtype=np.float64)
        self._started = False
        from .layout import Layout

        #: Slices of the observation's parts (``obs[env.obs_layout.prices]``).
        self.obs_layout = Layout(*self._grid.layout)

    @property
    def hours(self):
        """Hours in the period: the length of an episode."""
        return self._grid.hours

    @property
    def layout(self):
        """(buses, ESS, wind turbines, PV units): the parts of eq. 12's observation."""
        return self._grid.layout

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        obs = np.empty(self._m)
        self._grid.reset(obs)
        self._started = True
        return obs, {"hour": 0}

    def step(self, action):
        if not self._started:
            raise gym.error.ResetNeeded("call reset() before step()")
        a = np.asarray(action, dtype=np.float64)
        if a.ndim != 1:
            a = a.reshape(-1)
        obs = np.empty(self._m)
        # One new array a step, the info's arrays views into it.
        x = np.empty(self._x)
        reward, done, cost, violations, source, reason, hold_reason, flagged, hour = self._grid.step(a, obs, x, self._normalized)
        n = self._n
        info = {
            "source": source,
            "reason": reason,
            "hold_reason": hold_reason,
            "cost": cost,
            "violations": violations,
            "flagged": flagged,
            "high_risk_voltages": x[2 * n :],
            "p_ess_mw": x[:n],
            "soe": x[n : 2 * n],
            "hour": hour,
        }
        if done:
            self._started = False
        return obs, reward, done, False, info

    @property
    def guard_config(self):
        """The guard configuration this environment runs, as ``sa2co run``'s summary prints it."""
        import json

        return json.loads(self._grid.guard_config)

    def guard_record(self):
        """The guard's counts so far: decisions, exact checks, false negatives caught, false positives."""
        d, c, fn, fp = self._grid.record()
        return {"decisions": d, "exact_checks": c, "false_negatives_caught": fn, "false_positives": fp}
