//! `sa2co._core`: the native half of the `sa2co` Python package.
//!
//! - [`Grid`]: the dispatch MDP of the Rust learner, in process: the guard's replica is the grid
//!   ([`Guard::commit`]), each step is [`Guard::step`] (switching rule and eq. 14 reward; through
//!   [`sa2co_agent::guarded_step`], the learner's own action map, for normalised actions),
//!   configured by one [`GuardConfig`] with `sa2co run`'s default (verified, exact). The Gymnasium
//!   classes (`sa2co/env.py`) wrap it.
//! - [`AgentSession`]: the agent SDK ([`sa2co_ipc::agent::AgentSession`]) for a Python agent of
//!   a co-simulation (`sa2co run --agent python:FILE.py`, `sa2co/agent.py`): one copy of the wire.
//! - [`rust_rollout`]: the in-process reference (Rust policy, [`sa2co_guard::in_process::run`]) that
//!   the Python tests compare the environment against.
//!
//! Arrays cross as buffers (`numpy` arrays of float64), so a step allocates no Python list.

use pyo3::buffer::PyBuffer;
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyBytes, PyDict, PyList};
use sa2co_agent::policy::{Observation, Spec};
use sa2co_agent::guarded_step;
use sa2co_core::guard::GuardFlags;
use sa2co_core::Reserve;
use sa2co_guard::{Fallback, Guard, GuardConfig, LocalSolver, Mode, Transition};
use sa2co_sim::{Env, PeriodName, Scenario};
use sa2co_store::{shipped_model, SecurityFolder};
use std::path::{Path, PathBuf};
use std::sync::Arc;

fn err<E: std::fmt::Display>(e: E) -> PyErr {
    PyValueError::new_err(e.to_string())
}

/// The repository the package was built from: the scenarios, data and shipped models.
#[pyfunction]
fn source_root() -> String {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..").canonicalize().map_or_else(|_| format!("{}/..", env!("CARGO_MANIFEST_DIR")), |p| p.display().to_string())
}

fn read_f64(py: Python<'_>, obj: &Bound<'_, PyAny>) -> PyResult<Vec<f64>> {
    PyBuffer::<f64>::get(obj)?.to_vec(py)
}

fn write_f64(py: Python<'_>, obj: &Bound<'_, PyAny>, v: &[f64]) -> PyResult<()> {
    let b = PyBuffer::<f64>::get(obj)?;
    if b.item_count() != v.len() {
        return Err(PyValueError::new_err(format!("output buffer holds {} values, {} to write", b.item_count(), v.len())));
    }
    b.copy_from_slice(py, v)
}

/// The guard configuration of a [`Grid`], parsed as `sa2co run`'s flags are: `guard` is
/// `exact`, `network` (the frozen network shipped with the scenario's model, or `security`) or a
/// folder; `guard_mode` verified | paper | unguarded; `fallback` project | cost; `reserve`
/// persistence | none.
#[allow(clippy::too_many_arguments)]
fn guard_config(scenario_path: &Path, guard: &str, guard_mode: &str, fallback: &str, reserve: &str, exact_band: Option<f64>, security: Option<&str>) -> PyResult<GuardConfig> {
    let mode = <Mode as clap::ValueEnum>::from_str(guard_mode, false).map_err(|_| err(format!("guard_mode={guard_mode:?}: expected 'verified', 'paper' or 'unguarded'")))?;
    let fallback: Fallback = fallback.parse().map_err(|e| err(format!("fallback={fallback:?}: {e}")))?;
    let reserve: Reserve = reserve.parse().map_err(|e| err(format!("reserve={reserve:?}: {e}")))?;
    let policy_network = match security {
        Some(d) => Some(PathBuf::from(d)),
        None => Some(shipped_model(scenario_path).security()).filter(SecurityFolder::exists).map(|n| n.dir().to_path_buf()),
    };
    let flags = GuardFlags { assessor: guard.to_string(), exact_band, guard_mode: mode, fallback, reserve };
    flags.config(policy_network.as_deref()).map_err(|e| {
        let e = e.replace("--guard network", "guard='network'").replace("--guard", "guard").replace("--exact-band", "exact_band");
        err(format!("{e} (scenario {})", scenario_path.display()))
    })
}

/// One grid: a scenario's period, stepped by the Rust learner's guarded step.
#[pyclass(unsendable, module = "sa2co._core")]
struct Grid {
    // Declared before `_sc`, so it is dropped first: it borrows the scenario.
    guard: Guard<'static>,
    opt: LocalSolver,
    config: GuardConfig,
    risk: Vec<usize>,
    risk_ids: Vec<usize>,
    p: Vec<f64>,
    obs: Vec<f64>,
    last: Option<Transition>,
    _sc: Arc<Scenario>,
}

#[pymethods]
impl Grid {
    #[new]
    #[pyo3(signature = (scenario, period = "train", guard = "exact", guard_mode = "verified", fallback = "project", reserve = "persistence", exact_band = None, security = None))]
    #[allow(clippy::too_many_arguments)]
    fn new(scenario: &str, period: &str, guard: &str, guard_mode: &str, fallback: &str, reserve: &str, exact_band: Option<f64>, security: Option<&str>) -> PyResult<Self> {
        let path = PathBuf::from(scenario);
        let sc = Arc::new(Scenario::load(&path).map_err(|e| err(format!("loading scenario {scenario}: {e}")))?);
        // SAFETY: the scenario lives in the Arc held by this struct, dropped after `guard`
        // (field order); nothing hands the 'static reference out of the struct.
        let sc_ref: &'static Scenario = unsafe { &*Arc::as_ptr(&sc) };
        let period: PeriodName = period.parse().map_err(err)?;
        let config = guard_config(&path, guard, guard_mode, fallback, reserve, exact_band, security)?;
        let g = Guard::configured(sc_ref, period, &config).map_err(|e| err(format!("guard={guard:?}: {e:#}")))?;
        let opt = LocalSolver::with_fallback(sc_ref, config.fallback).map_err(|e| err(format!("setting up the optimiser: {e}")))?;
        let risk = sa2co_guard::risk::high_risk_buses(sc_ref).map_err(err)?;
        let risk_ids = risk.iter().map(|&i| sc_ref.network.buses[i].id).collect();
        Ok(Grid { guard: g, opt, config, risk, risk_ids, p: Vec::new(), obs: Vec::new(), last: None, _sc: sc })
    }

    #[getter]
    fn obs_len(&self) -> usize {
        self.guard.replica().env().layout().len()
    }
    #[getter]
    fn n_ess(&self) -> usize {
        self.guard.replica().env().layout().n_ess
    }
    #[getter]
    fn n_bus(&self) -> usize {
        self.guard.replica().env().layout().n_bus
    }
    #[getter]
    fn hours(&self) -> usize {
        self.guard.replica().env().hours()
    }
    #[getter]
    fn hour(&self) -> usize {
        self.guard.replica().env().hour()
    }
    /// Each ESS's power rating, MW: bounds of eq. 5–6 lie within ±it.
    #[getter]
    fn p_max(&self) -> Vec<f64> {
        self._sc.ess.iter().map(|e| e.p_max_mw).collect()
    }
    /// Bus ids of the high-risk buses (`sa2co_guard::risk`), whose voltages `info` reports.
    #[getter]
    fn risk_buses(&self) -> Vec<usize> {
        self.risk_ids.clone()
    }
    #[getter]
    fn layout(&self) -> (usize, usize, usize, usize) {
        let l = self.guard.replica().env().layout();
        (l.n_bus, l.n_ess, l.n_wt, l.n_pv)
    }
    #[getter]
    fn name(&self) -> String {
        self._sc.name.clone()
    }
    #[getter]
    fn unguarded(&self) -> bool {
        self.config.mode == Mode::Unguarded
    }
    /// The guard configuration this grid runs, as JSON (the run summary's `guard`).
    #[getter]
    fn guard_config(&self) -> String {
        serde_json::to_string(&self.config).expect("a guard configuration serialises")
    }

    /// Back to the first hour of the period; writes the observation (eq. 12) into `obs`.
    fn reset(&mut self, py: Python<'_>, obs: &Bound<'_, PyAny>) -> PyResult<()> {
        self.guard.replica_mut().restart().map_err(err)?;
        self.last = None;
        self.guard.replica().env().observe(&mut self.obs);
        write_f64(py, obs, &self.obs)
    }

    /// Writes the present observation into `obs`.
    fn observe(&mut self, py: Python<'_>, obs: &Bound<'_, PyAny>) -> PyResult<()> {
        self.guard.replica().env().observe(&mut self.obs);
        write_f64(py, obs, &self.obs)
    }

    /// One hour. `action`: float64 buffer, in [−1, 1] per ESS (`normalized`, the Rust learner's
    /// map onto the bounds) or MW. Writes the next observation into `obs` and, into `extra`,
    /// `[executed MW per ESS | SoE per ESS | |V| of each high-risk bus]`. Returns
    /// (reward, done, cost £, buses outside limits, source, reason, hold reason, flagged, hour).
    #[allow(clippy::type_complexity)]
    fn step(
        &mut self,
        py: Python<'_>,
        action: &Bound<'_, PyAny>,
        obs: &Bound<'_, PyAny>,
        extra: &Bound<'_, PyAny>,
        normalized: bool,
    ) -> PyResult<(f64, bool, f64, usize, &'static str, &'static str, &'static str, usize, usize)> {
        let a = read_f64(py, action)?;
        let env = self.guard.replica().env();
        if env.done() {
            return Err(PyRuntimeError::new_err(format!("the period has ended after {} hours; call reset()", env.hours())));
        }
        let s = if normalized {
            if a.len() != env.layout().n_ess {
                return Err(PyValueError::new_err(format!("{} actions given, the scenario has {} ESS", a.len(), env.layout().n_ess)));
            }
            let bounds = env.bounds();
            guarded_step(&mut self.guard, &mut self.opt, &a, &bounds, &mut self.p)
        } else {
            self.guard.step(Some(&a), &mut self.opt).map_err(anyhow::Error::from)
        }
        .map_err(|e| err(format!("{e:#}")))?;
        let env = self.guard.replica().env();
        env.observe(&mut self.obs);
        write_f64(py, obs, &self.obs)?;
        let mut x = Vec::with_capacity(2 * s.decision.p_ess_mw.len() + self.risk.len());
        x.extend_from_slice(&s.decision.p_ess_mw);
        x.extend_from_slice(env.soe());
        x.extend(self.risk.iter().map(|&i| env.voltages()[i]));
        write_f64(py, extra, &x)?;
        let d = &s.decision;
        let out = (s.reward, s.outcome.done, s.outcome.cost_gbp, s.outcome.violations, d.source.name(), d.reason.name(), d.hold_reason.name(), d.flagged, s.outcome.hour);
        self.last = Some(s);
        Ok(out)
    }

    /// The guard's record: (decisions, exact checks, false negatives caught, false positives).
    fn record(&self) -> (u64, u64, u64, u64) {
        let r = self.guard.record();
        (r.decisions, r.exact_checks, r.false_negatives_caught, r.false_positives)
    }
}

/// The Rust in-process run of a policy by name (`rule`, `idle`, `random:7`, …) over `steps`
/// hours of `period` from its start: with `guard="exact"` the in-process chain
/// ([`sa2co_guard::in_process::run`], the verified exact guard and the optimiser, as the
/// co-simulation's twin), with `None` the policy's commands executed as they are
/// ([`Env::step`]). Returns {"cost": [...], "soe": [[...]], "p_ess_mw": [[...]], "source": [...]}.
#[pyfunction]
#[pyo3(signature = (scenario, policy, steps, period = "test", guard = None))]
fn rust_rollout<'py>(py: Python<'py>, scenario: &str, policy: &str, steps: usize, period: &str, guard: Option<&str>) -> PyResult<Bound<'py, PyDict>> {
    let sc = Scenario::load(Path::new(scenario)).map_err(err)?;
    let period: PeriodName = period.parse().map_err(err)?;
    let spec: Spec = policy.parse().map_err(err)?;
    let mut pol = spec.build().map_err(|e| err(format!("{e:#}")))?;
    let mut env = Env::new(&sc, period).map_err(err)?;
    let layout = env.layout();
    let (mut cost, mut soe, mut power, mut source) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    match guard {
        None => {
            let mut obs = Vec::new();
            let mut p = vec![0.0; layout.n_ess];
            for step in 0..steps as u64 {
                env.observe(&mut obs);
                pol.act(&Observation { step, obs: &obs, layout }, &mut p);
                let r = env.step(&p).map_err(err)?;
                cost.push(r.cost_gbp);
                soe.push(env.soe().to_vec());
                power.push(p.clone());
                source.push("agent");
            }
        }
        Some("exact") => {
            let mut g = Guard::configured(&sc, period, &GuardConfig::default()).map_err(err)?;
            let mut opt = LocalSolver::new(&sc).map_err(err)?;
            sa2co_guard::in_process::run(&mut g, steps, &mut opt, &mut |step, obs, p| pol.act(&Observation { step, obs, layout }, p), &mut |s| {
                cost.push(s.result.cost_gbp);
                soe.push(s.soe.to_vec());
                power.push(s.decision.p_ess_mw.clone());
                source.push(s.decision.source.name());
            })
            .map_err(err)?;
        }
        Some(other) => return Err(PyValueError::new_err(format!("guard={other:?}: the reference runs 'exact' or None"))),
    }
    let d = PyDict::new(py);
    d.set_item("cost", cost)?;
    d.set_item("soe", soe)?;
    d.set_item("p_ess_mw", power)?;
    d.set_item("source", PyList::new(py, source)?)?;
    Ok(d)
}

/// One grid state a Python agent received.
#[pyclass(module = "sa2co._core", frozen)]
struct State {
    view: sa2co_ipc::agent::StateView,
}

#[pymethods]
impl State {
    #[getter]
    fn step(&self) -> u64 {
        self.view.step
    }
    #[getter]
    fn hour(&self) -> u64 {
        self.view.hour
    }
    #[getter]
    fn steps(&self) -> u64 {
        self.view.steps
    }
    #[getter]
    fn n_ess(&self) -> usize {
        self.view.layout.n_ess
    }
    #[getter]
    fn layout(&self) -> (usize, usize, usize, usize) {
        let l = self.view.layout;
        (l.n_bus, l.n_ess, l.n_wt, l.n_pv)
    }
    /// Eq. 12 as the bytes of float64 values (`numpy.frombuffer`).
    fn observation<'py>(&self, py: Python<'py>) -> Bound<'py, PyBytes> {
        f64_bytes(py, self.view.observation())
    }
    fn p_min<'py>(&self, py: Python<'py>) -> Bound<'py, PyBytes> {
        f64_bytes(py, self.view.p_min())
    }
    fn p_max<'py>(&self, py: Python<'py>) -> Bound<'py, PyBytes> {
        f64_bytes(py, self.view.p_max())
    }
}

fn f64_bytes<'py>(py: Python<'py>, v: &[f64]) -> Bound<'py, PyBytes> {
    // SAFETY: f64 has no padding and any byte is a valid u8; the length is in bytes.
    let b = unsafe { std::slice::from_raw_parts(v.as_ptr().cast::<u8>(), std::mem::size_of_val(v)) };
    PyBytes::new(py, b)
}

/// A run opened as one agent, through the Rust agent SDK.
#[pyclass(unsendable, module = "sa2co._core")]
struct AgentSession {
    inner: sa2co_ipc::agent::AgentSession,
}

#[pymethods]
impl AgentSession {
    /// `run`: the run id (16 hex digits), as `sa2co run` passes `--run`.
    #[new]
    #[pyo3(signature = (run, generation = 0, spin = false))]
    fn new(run: &str, generation: u32, spin: bool) -> PyResult<Self> {
        let run: sa2co_ipc::RunId = run.parse().map_err(err)?;
        let inner = sa2co_ipc::agent::AgentSession::builder(run).generation(generation).spin(spin).open().map_err(|e| PyRuntimeError::new_err(e.to_string()))?;
        Ok(AgentSession { inner })
    }

    #[getter]
    fn generation(&self) -> u32 {
        self.inner.generation()
    }

    /// Waits for the next state; `None` once the launcher asks this agent to stop (SIGTERM, SIGINT).
    fn next_state(&mut self) -> PyResult<Option<State>> {
        Ok(self.inner.next_state().map_err(|e| PyRuntimeError::new_err(e.to_string()))?.map(|view| State { view }))
    }

    /// Proposes `powers` (MW, + = charging, one per ESS) for `state`, and returns what was wrong
    /// with them, or `None`. Whatever length and values they have go as they are, for the guard to
    /// judge (a wrong length: out_of_bounds; NaN or inf: not_finite). What is not a sequence of
    /// numbers (`None`, a string, …) goes as one NaN per ESS, refused as not_finite at once, so
    /// the step does not wait for the agent's deadline.
    fn propose(&mut self, py: Python<'_>, state: &State, powers: &Bound<'_, PyAny>) -> PyResult<Option<String>> {
        let n = state.view.layout.n_ess;
        let got = if powers.is_none() || powers.is_instance_of::<pyo3::types::PyString>() || powers.is_instance_of::<PyBytes>() {
            Err(format!("act() returned {}, not a sequence of {n} numbers", powers.get_type().name().map_or_else(|_| "?".into(), |t| t.to_string())))
        } else {
            match PyBuffer::<f64>::get(powers).and_then(|b| b.to_vec(py)) {
                Ok(v) => Ok(v),
                Err(_) => powers
                    .extract::<Vec<f64>>()
                    .map_err(|e| format!("act() returned {}, not a sequence of {n} numbers ({e})", powers.get_type().name().map_or_else(|_| "?".into(), |t| t.to_string()))),
            }
        };
        let (p, problem) = match got {
            Ok(p) if p.len() != n => {
                let m = format!("act() returned {} powers, the grid has {n} ESS; proposed as it is (refused: out_of_bounds)", p.len());
                (p, Some(m))
            }
            Ok(p) if p.iter().any(|x| !x.is_finite()) => {
                let m = format!("act() returned non-finite powers {p:?}; proposed as they are (refused: not_finite)");
                (p, Some(m))
            }
            Ok(p) => (p, None),
            Err(m) => (vec![f64::NAN; n], Some(format!("{m}; proposed as NaN (refused: not_finite)"))),
        };
        self.inner.propose(&state.view, &p).map_err(|e| PyRuntimeError::new_err(e.to_string()))?;
        Ok(problem)
    }

    /// Proposes one NaN per ESS for `state` (an `act` that raised): refused as not_finite at once.
    fn propose_nan(&mut self, state: &State) -> PyResult<()> {
        let p = vec![f64::NAN; state.view.layout.n_ess];
        self.inner.propose(&state.view, &p).map_err(|e| PyRuntimeError::new_err(e.to_string()))
    }
}

/// Where each part of eq. 12's observation sits for a grid of this size ([`sa2co_ipc::ObsLayout`]):
/// name → (start, stop).
#[pyfunction]
fn obs_parts(n_bus: usize, n_ess: usize, n_wt: usize, n_pv: usize) -> Vec<(&'static str, usize, usize)> {
    let l = sa2co_ipc::ObsLayout { n_bus, n_ess, n_wt, n_pv };
    let r = |x: std::ops::Range<usize>| (x.start, x.end);
    [
        ("load", r(l.load())),
        ("p_r", (l.p_r(), l.p_r() + 1)),
        ("p_ess", r(l.p_ess())),
        ("soe", r(l.soe())),
        ("p_min", r(l.p_min())),
        ("p_max", r(l.p_max())),
        ("prices", r(l.prices())),
        ("wt", r(l.wt())),
        ("pv", r(l.pv())),
        ("all", (0, l.len())),
    ]
    .into_iter()
    .map(|(n, (a, b))| (n, a, b))
    .collect()
}

/// The Rust learner's action map ([`sa2co_agent::action_to_power`]): actions in [−1, 1] onto
/// each ESS's bounds [lo, hi], MW.
#[pyfunction]
fn action_to_power(py: Python<'_>, action: &Bound<'_, PyAny>, lo: &Bound<'_, PyAny>, hi: &Bound<'_, PyAny>) -> PyResult<Vec<f64>> {
    let (a, lo, hi) = (read_f64(py, action)?, read_f64(py, lo)?, read_f64(py, hi)?);
    if a.len() != lo.len() || a.len() != hi.len() {
        return Err(PyValueError::new_err(format!("{} actions for {} lower and {} upper bounds", a.len(), lo.len(), hi.len())));
    }
    Ok(a.iter().zip(lo.iter().zip(&hi)).map(|(&x, (&l, &h))| sa2co_agent::action_to_power(x, l, h)).collect())
}

#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<Grid>()?;
    m.add_class::<AgentSession>()?;
    m.add_class::<State>()?;
    m.add_function(wrap_pyfunction!(rust_rollout, m)?)?;
    m.add_function(wrap_pyfunction!(source_root, m)?)?;
    m.add_function(wrap_pyfunction!(obs_parts, m)?)?;
    m.add_function(wrap_pyfunction!(action_to_power, m)?)?;
    Ok(())
}
