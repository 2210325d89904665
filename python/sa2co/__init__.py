"""sa2co: safe real-time dispatch of energy storage, from Python.

- ``gymnasium.make("sa2co/ieee33-v0")`` (also ``sa2co/zh118-v0``, ``sa2co/ieee33-paper-v0``):
  the Rust learner's MDP in process (:class:`sa2co.env.Sa2coEnv`), behind the SA2CO guard
  configured as ``sa2co run`` configures it (default verified, exact; ``guard_mode="unguarded"``
  for none).
- ``sa2co run --agent python:FILE.py``: a Python agent in the four-process co-simulation
  (:mod:`sa2co.agent`); FILE defines ``act(observation) -> powers`` or a class with that method.
"""

import gymnasium as _gym

__all__ = ["Sa2coEnv", "SCENARIOS", "scenario_path", "source_root"]

# Gymnasium id -> scenario file stem under scenarios/.
SCENARIOS = {
    "sa2co/ieee33-v0": "ieee33",
    "sa2co/zh118-v0": "zh118",
    "sa2co/ieee33-paper-v0": "ieee33-paper",
}

for _id, _stem in SCENARIOS.items():
    if _id not in _gym.registry:
        _gym.register(id=_id, entry_point="sa2co.env:Sa2coEnv", kwargs={"scenario": _stem})


def source_root():
    """The sa2co checkout the package was built from (its scenarios/, data/ and models/);
    the environment variable SA2CO_ROOT names another."""
    import os

    from . import _core

    return os.environ.get("SA2CO_ROOT") or _core.source_root()


def scenario_path(scenario):
    """A scenario by name (``ieee33``, ``zh118``, ``ieee33-paper``, ``case69``) or file path."""
    import os

    if os.path.isfile(scenario):
        return os.path.abspath(scenario)
    path = os.path.join(source_root(), "scenarios", f"{scenario}.toml")
    if not os.path.isfile(path):
        raise ValueError(f"no scenario {scenario!r}: neither a file nor {path}")
    return path


def __getattr__(name):
    if name == "Sa2coEnv":
        from .env import Sa2coEnv

        return Sa2coEnv
    raise AttributeError(name)
