"""Python agents in the four-process co-simulation (`sa2co run --agent python:FILE.py`)."""

import os
import textwrap
import time

import pytest

from conftest import EXAMPLES, swap

RULE = os.path.join(EXAMPLES, "rule.py")
# What a trace says of a step, timing aside: everything but the generation.
COLUMNS = ["step", "hour", "source", "reason", "hold_reason", "cost_gbp", "reward", "violations", "min_vm_pu", "max_vm_pu"]


def same_steps(a, b):
    """Every column of two traces but the agent's generation, as text (the launcher writes floats
    in their shortest round-trip form, so equal text is equal bits)."""
    assert len(a) == len(b)
    cols = [c for c in a[0] if c != "generation"]
    assert set(COLUMNS) <= set(cols) and any(c.startswith("soe_") for c in cols) and any(c.startswith("p_ess_mw_") for c in cols)
    for i, (x, y) in enumerate(zip(a, b)):
        assert {c: x[c] for c in cols} == {c: y[c] for c in cols}, f"step {i}"


def complete(summary, trace, steps):
    assert summary["steps"] == steps
    assert sum(summary["commands"].values()) == steps
    assert summary["refused_commands"] == 0, "the simulator was offered no unassessed command"
    assert [int(r["step"]) for r in trace] == list(range(steps))
    assert all(r["source"] in ("agent", "optimiser", "hold") for r in trace)


def test_the_python_rule_is_the_rust_rule_bit_for_bit(cosim):
    rust, rust_trace, _ = cosim(["--days", "5", "--agent", "rule"]).finish()
    py, py_trace, _ = cosim(["--days", "5", "--agent", f"python:{RULE}"]).finish()
    complete(py, py_trace, 120)
    assert py["agent"] == f"python:{os.path.realpath(RULE)}"
    same_steps(py_trace, rust_trace)
    assert py["commands"] == rust["commands"] and py["commands"]["agent"] > 0
    assert py["cost_per_day"] == rust["cost_per_day"]


BAD = {
    "raises": ("def act(obs):\n    raise RuntimeError('broken on purpose')\n", "not_finite", "act() raised"),
    "nan": ("import math\ndef act(obs):\n    return [math.nan] * 4\n", "not_finite", "non-finite powers"),
    "short": ("def act(obs):\n    return [0.0, 0.0]\n", "out_of_bounds", "returned 2 powers, the grid has 4 ESS"),
    "string": ("class Agent:\n    def act(self, obs):\n        return 'charge'\n", "not_finite", "act() returned str"),
}


@pytest.mark.parametrize("kind", sorted(BAD))
def test_a_bad_python_agent_is_refused_with_its_reason_and_the_run_completes(cosim, tmp_path, kind):
    code, reason, said = BAD[kind]
    f = tmp_path / f"{kind}.py"
    f.write_text(code)
    summary, trace, stderr = cosim(["--days", "1", "--agent", f"python:{f}"]).finish()
    complete(summary, trace, 24)
    assert summary["commands"]["agent"] == 0, "nothing the agent proposed was executed"
    assert summary["fallback_reasons"] == {reason: 24}, summary["fallback_reasons"]
    assert all(r["reason"] == reason for r in trace)
    assert said in stderr
    assert summary["unsafe_executed"] == 0


def test_a_file_without_act_is_told(tmp_path):
    import subprocess
    import sys

    f = tmp_path / "nothing.py"
    f.write_text("x = 1\n")
    out = subprocess.run([sys.executable, "-m", "sa2co.agent", str(f), "--run", "0000000000000001"], capture_output=True, text=True, timeout=120)
    assert out.returncode != 0 and "defines neither act(observation)" in out.stderr


def test_swapping_from_the_rust_agent_to_a_python_agent_loses_no_step(cosim):
    # Real time with slack: the Python agent imports numpy and the native core on a
    # loaded 2-core machine before it is ready; the Rust agent serves until then.
    steps = 96
    r = cosim(["--days", "4", "--realtime", "100", "--agent", "rule"])
    r.wait_started()
    time.sleep(1.0)
    said = swap(r.run_id, f"python:{RULE}")
    assert "generation 1" in said
    summary, trace, _ = r.finish()
    complete(summary, trace, steps)
    sw = summary["swaps"][0]
    first_new = sw["first_step_of_new_agent"]
    requested = sw["requested_at_step"]
    assert first_new is not None, "the Python agent took over"
    assert 3 < requested < steps - 10 and first_new >= requested
    for i, row in enumerate(trace):
        if row["source"] != "agent":
            continue
        if i < requested:
            assert row["generation"] == "0", f"step {i}"
        if i >= first_new:
            assert row["generation"] == "1", f"step {i}: the Rust agent is gone"
    # No step lost: each has a command, and the fallback covered none while the Python agent
    # started (the Rust one served until it was ready).
    assert sw["fallback_steps"] == sum(1 for row in trace[requested:first_new] if row["source"] != "agent")
    assert sw["fallback_steps"] == 0, sw
    assert any(row["generation"] == "1" and row["source"] == "agent" for row in trace)
    assert all(x["status"] == "exit code 0" for x in summary["agent_exits"]), summary["agent_exits"]


@pytest.mark.parametrize("fault", ["kill", "stop"])
def test_a_python_agent_that_dies_or_hangs_is_restarted(cosim, fault):
    """Supervision as for a Rust agent: kill -9 is seen by waitpid, a hang (SIGSTOP) by the
    agent's missed deadlines; the replacement is the same Python file, the next generation."""
    import signal

    steps = 96
    r = cosim(["--days", "4", "--realtime", "100", "--agent", f"python:{RULE}"])
    r.wait_started()
    time.sleep(1.0)
    pid = r.pids["agent"]
    os.kill(pid, signal.SIGKILL if fault == "kill" else signal.SIGSTOP)
    summary, trace, stderr = r.finish()
    complete(summary, trace, steps)
    (x,) = summary["restarts"]
    assert x["role"] == "agent" and x["pid"] == pid
    # (The hung one is killed by the supervisor.)
    if fault == "kill":
        assert x["cause"] == "exited (signal 9)", x
    else:
        assert x["cause"].startswith("hung: "), x
    back = x["recovered_at_step"]
    assert back is not None and back < steps, x
    assert all(row["source"] == "agent" and row["generation"] == "1" for row in trace[back:]), "the restarted Python agent serves every step after"
    if fault == "stop":
        at = x["at_step"]
        assert all(row["reason"] == "agent_late" for row in trace[at - 3 : at])


@pytest.mark.parametrize("flags, kwargs", [([], {}), (["--guard-mode", "unguarded"], {"guard_mode": "unguarded"}), (["--fallback", "cost", "--guard-mode", "paper"], {"fallback": "cost", "guard_mode": "paper"}), (["--reserve", "none"], {"reserve": "none"})])
def test_the_environment_runs_the_guard_sa2co_run_runs(cosim, flags, kwargs):
    """One guard configuration: given the same settings (none: the default, verified and exact),
    the Gymnasium environment and the co-simulation's guard process report the same one."""
    import gymnasium as gym

    summary, _, _ = cosim(["--days", "1", "--agent", "rule", *flags]).finish()
    assert gym.make("sa2co/ieee33-v0", **kwargs).unwrapped.guard_config == summary["guard"]
