//! Exact AC power flow: the ground truth for every executed command.
//!
//! Two solvers of the same equations (eq. 7–10): [`NewtonRaphson`], the general polar method on
//! the sparse bus admittance matrix (PYPOWER's `newtonpf`), and [`RadialSweep`], a
//! backward/forward current sweep for single-source radial feeders, the hot path. Both stop when the largest active or reactive
//! power mismatch is below [`TOLERANCE_PU`] and return an error rather than an unconverged state.

mod lu;
mod newton;
mod sweep;

pub use newton::{NewtonOptions, NewtonRaphson, Start};
pub use sweep::RadialSweep;

use crate::error::Result;
use crate::network::{BusKind, Network};

/// Largest allowed |ΔP| or |ΔQ| at any bus, p.u. of the system base.
pub const TOLERANCE_PU: f64 = 1e-9;
/// Iteration caps: Newton converges quadratically, the sweep linearly. Newton's is the default
/// of [`NewtonOptions::max_iter`] (MATPOWER's `pf.nr.max_it` is 10).
pub const NEWTON_MAX_IT: usize = 20;
pub const SWEEP_MAX_IT: usize = 200;

/// Net power injected at each bus (generation minus load), MW and MVAr, by internal bus index.
#[derive(Debug, Clone, PartialEq)]
pub struct Injections {
    pub p_mw: Vec<f64>,
    pub q_mvar: Vec<f64>,
}

impl Injections {
    /// The case's own loads, scaled, and its generators' scheduled outputs (P at PV and PQ
    /// buses, Q at PQ buses; the rest are power-flow outputs): the base case of `runpf` when
    /// `scale` is 1.
    pub fn from_loads(net: &Network, scale: f64) -> Self {
        let mut inj = Injections { p_mw: net.buses.iter().map(|b| -b.pd_mw * scale).collect(), q_mvar: net.buses.iter().map(|b| -b.qd_mvar * scale).collect() };
        for g in &net.gens {
            match net.buses[g.bus].kind {
                BusKind::Slack => {}
                BusKind::Pv => inj.p_mw[g.bus] += g.pg_mw,
                BusKind::Pq => inj.add(g.bus, g.pg_mw, g.qg_mvar),
            }
        }
        inj
    }

    /// Adds generation at an internal bus index.
    pub fn add(&mut self, bus: usize, p_mw: f64, q_mvar: f64) {
        self.p_mw[bus] += p_mw;
        self.q_mvar[bus] += q_mvar;
    }
}

/// A converged operating point.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Solution {
    pub vm_pu: Vec<f64>,
    pub va_rad: Vec<f64>,
    pub iterations: usize,
    /// Largest |ΔP|, |ΔQ| at the returned state, p.u.
    pub mismatch_pu: f64,
    /// Power delivered by the substation (the reference buses' generators): P_r of eq. 1.
    pub slack_p_mw: f64,
    pub slack_q_mvar: f64,
    /// Reactive output of each source in [`Network::sources`] order (reference buses, then PV
    /// buses): what balances the bus, beyond the injections given.
    pub source_q_mvar: Vec<f64>,
    /// Series losses, Σ r·|I|² over in-service branches.
    pub loss_mw: f64,
    /// Where the solver started: "case" (the file's Vm∠Va), "dc", "previous solution", or
    /// "slack" (the sweep's start).
    pub start: &'static str,
    /// Why it did not start where it was asked to (an earlier start that failed), if it did not.
    pub start_note: Option<String>,
}

impl Solution {
    pub fn min_vm(&self) -> (usize, f64) {
        extreme(&self.vm_pu, |a, b| a < b)
    }
    pub fn max_vm(&self) -> (usize, f64) {
        extreme(&self.vm_pu, |a, b| a > b)
    }
}

fn extreme(v: &[f64], better: impl Fn(f64, f64) -> bool) -> (usize, f64) {
    let mut best = (0, v[0]);
    for (i, &x) in v.iter().enumerate().skip(1) {
        if better(x, best.1) {
            best = (i, x);
        }
    }
    best
}

sa2co_core::choice! {
    /// Which solver to use.
    #[derive(Default)]
    pub enum Method, "power-flow method" {
        Newton => "newton" | "nr",
        #[default]
        Sweep => "sweep" | "bfs",
        /// The sweep where it applies (single-source radial feeder, no transformer), else Newton.
        Auto => "auto",
    }
}

/// A solver with its buffers set up for one network, reused call after call.
pub trait PowerFlowSolver {
    fn solve_into(&mut self, inj: &Injections, out: &mut Solution) -> Result<()>;

    fn solve(&mut self, inj: &Injections) -> Result<Solution> {
        let mut out = Solution::default();
        self.solve_into(inj, &mut out)?;
        Ok(out)
    }
}

/// The radial sweep where it applies, else Newton–Raphson: the solver for a network of any shape.
// One per network, made once: the Newton variant's size costs nothing a Box would save.
#[allow(clippy::large_enum_variant)]
pub enum AutoSolver {
    Sweep(RadialSweep),
    Newton(NewtonRaphson),
}

impl AutoSolver {
    pub fn new(net: &Network) -> Self {
        match RadialSweep::new(net) {
            Ok(s) => AutoSolver::Sweep(s),
            Err(_) => AutoSolver::Newton(NewtonRaphson::new(net)),
        }
    }

    /// The method chosen.
    pub fn method(&self) -> Method {
        match self {
            AutoSolver::Sweep(_) => Method::Sweep,
            AutoSolver::Newton(_) => Method::Newton,
        }
    }
}

impl PowerFlowSolver for AutoSolver {
    fn solve_into(&mut self, inj: &Injections, out: &mut Solution) -> Result<()> {
        match self {
            AutoSolver::Sweep(s) => s.solve_into(inj, out),
            AutoSolver::Newton(n) => n.solve_into(inj, out),
        }
    }
}

/// Solves one network for a sequence of injections (the hours of a day, say), each solve
/// starting from the previous solution, the solver's set-up (and Newton's LU analysis) reused:
/// lightsim2grid's `TimeSerie`. `Auto` chooses as [`AutoSolver`] does.
pub fn run_series(net: &Network, injs: &[Injections], method: Method, opts: NewtonOptions) -> Result<(Vec<Solution>, Method)> {
    let newton = |net: &Network| NewtonRaphson::with_options(net, opts).solve_series(injs);
    let sweep = |s: &mut RadialSweep| -> Result<Vec<Solution>> {
        let mut out: Vec<Solution> = Vec::with_capacity(injs.len());
        for inj in injs {
            let mut sol = Solution::default();
            match out.last() {
                None => s.solve_into(inj, &mut sol)?,
                Some(prev) => s.solve_from(inj, prev, &mut sol)?,
            }
            out.push(sol);
        }
        Ok(out)
    };
    match method {
        Method::Newton => Ok((newton(net)?, method)),
        Method::Sweep => Ok((sweep(&mut RadialSweep::new(net)?)?, method)),
        Method::Auto => match RadialSweep::new(net) {
            Ok(mut s) => Ok((sweep(&mut s)?, Method::Sweep)),
            Err(_) => Ok((newton(net)?, Method::Newton)),
        },
    }
}

/// [`run_with`] with Newton's options (iteration limit, start).
pub fn run_with_options(net: &Network, inj: &Injections, method: Method, opts: NewtonOptions) -> Result<(Solution, Method)> {
    match method {
        Method::Newton => Ok((NewtonRaphson::with_options(net, opts).solve(inj)?, method)),
        Method::Sweep => Ok((RadialSweep::new(net)?.solve(inj)?, method)),
        Method::Auto => match RadialSweep::new(net) {
            Ok(mut s) => Ok((s.solve(inj)?, Method::Sweep)),
            Err(_) => Ok((NewtonRaphson::with_options(net, opts).solve(inj)?, Method::Newton)),
        },
    }
}

/// One-shot power flow with the chosen method.
pub fn run(net: &Network, inj: &Injections, method: Method) -> Result<Solution> {
    run_with(net, inj, method).map(|(s, _)| s)
}

/// [`run`], also saying which method solved it (`Auto` resolved).
pub fn run_with(net: &Network, inj: &Injections, method: Method) -> Result<(Solution, Method)> {
    run_with_options(net, inj, method, NewtonOptions::default())
}
