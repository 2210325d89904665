"""Where each part of eq. 12's observation sits (the wire's ``ObsLayout``, from the Rust core)."""

import numpy as np


class Layout:
    """Slices into an observation: ``load``, ``p_r``, ``p_ess``, ``soe``, ``p_min``, ``p_max``,
    ``prices`` (the present hour's price first, then the next 23), ``wt``, ``pv``."""

    def __init__(self, n_bus, n_ess, n_wt, n_pv):
        from . import _core

        self.n_bus, self.n_ess, self.n_wt, self.n_pv = n_bus, n_ess, n_wt, n_pv
        for name, start, stop in _core.obs_parts(n_bus, n_ess, n_wt, n_pv):
            setattr(self, name, slice(start, stop))
        self.len = self.all.stop

    def __repr__(self):
        return f"Layout(n_bus={self.n_bus}, n_ess={self.n_ess}, n_wt={self.n_wt}, n_pv={self.n_pv})"

    def bounds(self, obs):
        """(P_min, P_max) of each ESS at the present SoE, MW (eq. 5-6)."""
        return obs[self.p_min], obs[self.p_max]

    def action_to_power(self, obs, action):
        """The Rust learner's map of actions in [-1, 1] onto the present bounds, MW."""
        from . import _core

        lo, hi = self.bounds(obs)
        a = np.ascontiguousarray(action, dtype=np.float64).reshape(-1)
        return np.array(_core.action_to_power(a, np.ascontiguousarray(lo), np.ascontiguousarray(hi)))


class Context:
    """What an ``act(observation, context)`` of two parameters is given besides the observation."""

    def __init__(self, layout, step=0, hour=0, steps=0):
        self.layout, self.step, self.hour, self.steps = layout, step, hour, steps

    def __getattr__(self, name):
        # ctx.prices, ctx.p_max, ...: the layout's slices.
        if name == "layout":
            raise AttributeError(name)
        return getattr(self.layout, name)
