"""A Python agent in a co-simulation: ``python3 -m sa2co.agent FILE.py --run HEX --generation N [--spin]``.

``sa2co run --agent python:FILE.py`` and ``sa2co swap --agent python:FILE.py`` start it with the
arguments every agent gets. FILE defines ``act(observation) -> powers`` (observation: eq. 12 as a
float64 numpy array; powers: one MW value per ESS, + = charging), or a class with that method,
which is instantiated with no arguments (a class named ``Agent`` first, if there are several).
An ``act(observation, context)`` of two parameters is also given a :class:`sa2co.layout.Context`:
the layout's slices (``context.prices``, ``context.p_min``, ...), the step and the hour.

The observation is read-only (it is the bytes the state arrived in); copy it to change it.

The wire is the Rust agent SDK's (``sa2co_ipc::agent::AgentSession``, through ``sa2co._core``):
the guard, deadlines, supervision, swaps and the fallback treat this process exactly as a Rust
agent. What ``act`` gives is proposed as it is and the guard judges it: a wrong length is
refused as ``out_of_bounds``, NaN or inf as ``not_finite``. An exception in ``act``, or an
answer that is not a sequence of numbers, is told on stderr and proposed as NaN, so the guard
refuses it at once (``not_finite``) and the step does not wait for the agent's deadline; the
agent goes on with the next state. Nothing is executed that the guard has not assessed.
"""

import argparse
import importlib.util
import inspect
import os
import sys
import traceback

import numpy as np

# Messages of each kind told in full before they are only counted.
TELL = 5


def load(file):
    """The ``act`` callable FILE defines: a function, or the method of a new instance of a class."""
    path = os.path.abspath(file)
    if not os.path.isfile(path):
        raise SystemExit(f"sa2co.agent: no such file: {file}")
    sys.path.insert(0, os.path.dirname(path))
    spec = importlib.util.spec_from_file_location("sa2co_user_agent", path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod
    spec.loader.exec_module(mod)
    return find_act(mod, file)


def find_act(mod, file="the module"):
    act = getattr(mod, "act", None)
    if callable(act) and not inspect.isclass(act):
        return act
    classes = [c for _, c in inspect.getmembers(mod, inspect.isclass) if c.__module__ == mod.__name__ and callable(getattr(c, "act", None))]
    classes.sort(key=lambda c: c.__name__ != "Agent")
    if not classes:
        raise SystemExit(f"sa2co.agent: {file} defines neither act(observation) -> powers nor a class with an act method")
    return classes[0]().act


def arity(act):
    """1 for act(observation), 2 for act(observation, context)."""
    try:
        params = [p for p in inspect.signature(act).parameters.values() if p.kind in (p.POSITIONAL_ONLY, p.POSITIONAL_OR_KEYWORD) and p.default is p.empty]
    except (TypeError, ValueError):
        return 1
    return 2 if len(params) >= 2 else 1


class Telling:
    """Tells each kind of problem TELL times on stderr, then counts it."""

    def __init__(self):
        self.counts = {}

    def __call__(self, kind, step, text):
        c = self.counts[kind] = self.counts.get(kind, 0) + 1
        if c <= TELL:
            more = " (further ones are counted, not told)" if c == TELL else ""
            print(f"sa2co.agent: step {step}: {text}{more}", file=sys.stderr, flush=True)

    def summary(self):
        if self.counts:
            told = ", ".join(f"{k}: {v}" for k, v in sorted(self.counts.items()))
            print(f"sa2co.agent: problems over the run: {told}", file=sys.stderr, flush=True)


def serve(session, act):
    """Proposes act(observation) for each state until the launcher stops this agent.

    Kept short: every Python operation here is paid on each step, on caches the other processes
    of the run have just used. The checks of what ``act`` returned (type, length, finite) are the
    native core's, after the proposal is sent."""
    from .layout import Context, Layout

    tell = Telling()
    two = arity(act) == 2
    ctx = None
    frombuffer, f64 = np.frombuffer, np.float64
    try:
        while True:
            st = session.next_state()
            if st is None:
                break
            # Read-only: the array is the bytes the state came in.
            obs = frombuffer(st.observation(), dtype=f64)
            try:
                if two:
                    if ctx is None or ctx.layout_of != st.layout:
                        ctx = Context(Layout(*st.layout))
                        ctx.layout_of = st.layout
                    ctx.step, ctx.hour, ctx.steps = st.step, st.hour, st.steps
                    out = act(obs, ctx)
                else:
                    out = act(obs)
            except Exception:
                session.propose_nan(st)
                tell("exception", st.step, "act() raised; proposed as NaN (refused: not_finite):\n" + traceback.format_exc().rstrip())
                continue
            problem = session.propose(st, out)
            if problem is not None:
                tell("bad output", st.step, problem)
    except KeyboardInterrupt:
        pass
    tell.summary()


def main(argv=None):
    ap = argparse.ArgumentParser(prog="python3 -m sa2co.agent", description="An sa2co agent written in Python: proposes act(observation) for each grid state of a co-simulated run")
    ap.add_argument("file", help="a Python file defining act(observation) -> powers, or a class with that method")
    ap.add_argument("--run", required=True, help="run id (16 hex digits)")
    ap.add_argument("--generation", type=int, default=0, help="0 for the run's first agent, +1 per swap")
    ap.add_argument("--spin", action="store_true", help="poll instead of blocking on events")
    a = ap.parse_args(argv)
    # The agent is loaded before the session opens: readiness, which the launcher waits for
    # (and a swap waits for before it stops the old agent), means ready to act.
    act = load(a.file)
    from . import _core

    session = _core.AgentSession(a.run, a.generation, a.spin)
    serve(session, act)


if __name__ == "__main__":
    main()
