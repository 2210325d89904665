//! Simple policies: the baselines every learned agent is compared with, and the agents the
//! co-simulation runs until checkpoints exist. In-process runs and the `sa2co-agent` process use
//! this same code, so both give the same commands for the same observations.

use crate::action_to_power;
use crate::features::ObsNorm;
use crate::train::SacConfig;
use anyhow::Context;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use sa2co_nn::mlp::Mlp;
pub use sa2co_nn::mlp::Precision;
use sa2co_sim::env::ObsLayout;
use sa2co_sim::Scenario;
use sa2co_solver::mpc::Mpc;
use sa2co_store::PolicyFolder;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::str::FromStr;

/// What a policy sees at one step: eq. 12 in [`ObsLayout`] order.
#[derive(Debug, Clone, Copy)]
pub struct Observation<'a> {
    pub step: u64,
    pub obs: &'a [f64],
    pub layout: ObsLayout,
}

impl Observation<'_> {
    /// Power bounds of eq. 5–6 at the present SoE, MW.
    pub fn bounds(&self) -> (&[f64], &[f64]) {
        (&self.obs[self.layout.p_min()], &self.obs[self.layout.p_max()])
    }
    /// C_e(t), then the look-ahead, £/MWh.
    pub fn prices(&self) -> &[f64] {
        &self.obs[self.layout.prices()]
    }
}

pub trait Policy {
    /// Writes one power per ESS (MW, + = charging) into `out`.
    fn act(&mut self, o: &Observation, out: &mut [f64]);
}

/// A policy by name, as `--agent` takes it: `idle`, `rule[:MARGIN_GBP_PER_MWH]`, `random[:SEED]`,
/// `mpc[:SCENARIO_FILE]` (`sa2co run` gives a bare `mpc` the run's scenario), or the path of a
/// trained SAC policy folder (`sac.json` + `actor.safetensors`, as
/// `sa2co train` writes into `<run>/policy/`), run in f32, or `int8:FOLDER` to run its actor
/// with int8 weights ([`sa2co_nn::quant`]).
#[derive(Debug, Clone, PartialEq)]
pub enum Spec {
    Idle,
    Rule {
        margin_gbp_per_mwh: f64,
    },
    Random {
        seed: u64,
    },
    /// Stress policies, for anyone testing a guard: every ESS at its charge bound, at its
    /// discharge bound, or each at a random one of the two (random corners of the feasible box).
    MaxCharge,
    MaxDischarge,
    Extremes {
        seed: u64,
    },
    /// Model-predictive control on the network and ESS of this scenario file.
    Mpc {
        scenario: Option<PathBuf>,
    },
    Checkpoint(PathBuf, Precision),
}

/// How `--agent` asks for a trained policy's actor in int8.
pub const INT8_PREFIX: &str = "int8:";

/// Default margin of the rule: an eighth of the test period's mean daily price spread.
pub const DEFAULT_MARGIN_GBP_PER_MWH: f64 = 3.0;

impl FromStr for Spec {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        let (name, arg) = match s.split_once(':') {
            Some((n, a)) => (n, Some(a)),
            None => (s, None),
        };
        let bad = |what: &str| format!("'{s}': {what}");
        let (precision, folder) = match s.strip_prefix(INT8_PREFIX) {
            Some(f) => (Precision::Int8, f),
            None => (Precision::F32, s),
        };
        let path = Path::new(folder);
        if path.is_dir() {
            return if sa2co_store::PolicyFolder::new(path).exists() {
                Ok(Spec::Checkpoint(path.to_path_buf(), precision))
            } else {
                Err(bad("a folder, but not a SAC policy (no sac.json in it)"))
            };
        }
        if precision == Precision::Int8 {
            return Err(bad("int8: takes a trained policy folder, and there is no such folder"));
        }
        match (name, arg) {
            ("idle", None) => Ok(Spec::Idle),
            ("rule", None) => Ok(Spec::Rule { margin_gbp_per_mwh: DEFAULT_MARGIN_GBP_PER_MWH }),
            ("rule", Some(a)) => match a.parse::<f64>() {
                Ok(m) if m.is_finite() && m >= 0.0 => Ok(Spec::Rule { margin_gbp_per_mwh: m }),
                _ => Err(bad("the rule's margin must be a non-negative number of GBP/MWh")),
            },
            ("random", None) => Ok(Spec::Random { seed: 0 }),
            ("random", Some(a)) => a.parse().map(|seed| Spec::Random { seed }).map_err(|_| bad("the seed must be a whole number")),
            ("max-charge", None) => Ok(Spec::MaxCharge),
            ("max-discharge", None) => Ok(Spec::MaxDischarge),
            ("extremes", None) => Ok(Spec::Extremes { seed: 0 }),
            ("extremes", Some(a)) => a.parse().map(|seed| Spec::Extremes { seed }).map_err(|_| bad("the seed must be a whole number")),
            ("mpc", None) => Ok(Spec::Mpc { scenario: None }),
            ("mpc", Some(a)) if Path::new(a).is_file() => std::path::absolute(a).map(|p| Spec::Mpc { scenario: Some(p) }).map_err(|e| bad(&e.to_string())),
            ("mpc", Some(_)) => Err(bad("MPC's parameter is a scenario file, and there is no such file")),
            ("idle" | "max-charge" | "max-discharge", Some(_)) => Err(bad("this policy takes no parameter")),
            _ => Err(bad("unknown policy (idle, rule[:MARGIN], random[:SEED], max-charge, max-discharge, extremes[:SEED], mpc[:SCENARIO], or a trained policy folder)")),
        }
    }
}

impl Spec {
    /// The policy, ready to act; a checkpoint is loaded here (and may fail).
    pub fn build(&self) -> anyhow::Result<Box<dyn Policy + Send>> {
        Ok(match self {
            Spec::Idle => Box::new(Idle),
            Spec::Rule { margin_gbp_per_mwh } => Box::new(Rule { margin_gbp_per_mwh: *margin_gbp_per_mwh }),
            Spec::Random { seed } => Box::new(Random { seed: *seed }),
            Spec::MaxCharge => Box::new(Bound::Charge),
            Spec::MaxDischarge => Box::new(Bound::Discharge),
            Spec::Extremes { seed } => Box::new(Extremes { seed: *seed }),
            Spec::Mpc { scenario: Some(file) } => {
                let sc = Scenario::load(file).map_err(|e| anyhow::anyhow!("mpc: {e}"))?;
                Box::new(MpcPolicy::new(Mpc::for_scenario(&sc)?))
            }
            Spec::Mpc { scenario: None } => anyhow::bail!("mpc needs the scenario whose network and ESS it controls: mpc:SCENARIO_FILE"),
            Spec::Checkpoint(dir, precision) => Box::new(Trained::load(dir, *precision)?),
        })
    }
}

/// A trained SAC actor, acting with its mean action (no exploration noise at deployment),
/// evaluated in plain Rust: in f32 the same numbers as libtorch's forward pass, without its
/// dispatch; in int8 within the roundings' bound of them.
#[derive(Clone)]
pub struct Trained {
    norm: ObsNorm,
    actor: Mlp,
    x: Vec<f32>,
}

/// A policy folder's `sac.json`: the sizes, the settings it was trained with and the
/// observation normalisation ([`PolicyFolder`]).
#[derive(Serialize, Deserialize)]
pub struct PolicyMeta {
    pub obs_dim: usize,
    pub act_dim: usize,
    pub cfg: SacConfig,
    pub norm: ObsNorm,
    pub updates: u64,
}

impl PolicyMeta {
    pub fn load(files: &PolicyFolder) -> anyhow::Result<Self> {
        let path = files.meta();
        let text = std::fs::read_to_string(&path).with_context(|| format!("reading {}", path.display()))?;
        serde_json::from_str(&text).with_context(|| format!("parsing {}", path.display()))
    }
}

impl Trained {
    /// Reads a policy folder written by training (`sac.json` and the actor's weights) without libtorch.
    pub fn load(dir: &Path, precision: Precision) -> anyhow::Result<Self> {
        let files = PolicyFolder::new(dir);
        let meta = PolicyMeta::load(&files)?;
        let actor = Mlp::from_tensors("actor.", 3, &Mlp::read_safetensors(&files.actor())?).with_context(|| format!("{}", files.actor().display()))?;
        anyhow::ensure!(
            actor.n_in() == meta.obs_dim && actor.n_out() == 2 * meta.act_dim,
            "{}: an actor of {} inputs and {} outputs, but {} says {} observations and {} actions",
            files.actor().display(),
            actor.n_in(),
            actor.n_out(),
            files.meta().display(),
            meta.obs_dim,
            meta.act_dim
        );
        Ok(Trained { actor: actor.with_precision(precision), norm: meta.norm, x: Vec::new() })
    }

    /// A policy of an actor and the normalisation it was trained with (a learner's actor as it
    /// stands, for instance).
    pub fn new(actor: Mlp, norm: ObsNorm) -> Self {
        Trained { actor, norm, x: Vec::new() }
    }

    /// The mean action in [−1, 1] for a raw observation.
    pub fn mean_action(&mut self, obs: &[f64], out: &mut [f64]) {
        self.norm.apply(obs, &mut self.x);
        let y = self.actor.forward(self.x.iter().copied());
        for (a, &m) in out.iter_mut().zip(y) {
            *a = f64::from(m.tanh());
        }
    }
}

impl Policy for Trained {
    fn act(&mut self, o: &Observation, out: &mut [f64]) {
        self.mean_action(o.obs, out);
        let (lo, hi) = o.bounds();
        for (k, p) in out.iter_mut().enumerate() {
            *p = action_to_power(*p, lo[k], hi[k]);
        }
    }
}

/// Every ESS at zero: the uncontrolled feeder.
pub struct Idle;

impl Policy for Idle {
    fn act(&mut self, _: &Observation, out: &mut [f64]) {
        out.fill(0.0);
    }
}

/// Price-threshold arbitrage: charge at the full bound when the present price is below the mean
/// of the 24-h look-ahead by more than the margin, discharge at the full bound when above it.
pub struct Rule {
    pub margin_gbp_per_mwh: f64,
}

impl Policy for Rule {
    fn act(&mut self, o: &Observation, out: &mut [f64]) {
        let prices = o.prices();
        let mean = prices.iter().sum::<f64>() / prices.len() as f64;
        let now = prices[0];
        let (lo, hi) = o.bounds();
        let pick: &[f64] = if now < mean - self.margin_gbp_per_mwh {
            hi
        } else if now > mean + self.margin_gbp_per_mwh {
            lo
        } else {
            out.fill(0.0);
            return;
        };
        out.copy_from_slice(pick);
    }
}

/// Model-predictive control (`sa2co_solver::mpc`): a rolling 24-hour SOCP on persistence
/// forecasts, the first hour executed. It sees the observations and their steps, nothing else.
pub struct MpcPolicy {
    mpc: Mpc,
    /// Decisions whose 24-hour problem was not AC-verified (infeasible or unverified).
    pub not_optimal: usize,
    /// Decisions the solver refused with an error, by step and error; the ESS idle for those hours.
    pub failures: Vec<(u64, String)>,
}

impl MpcPolicy {
    pub fn new(mpc: Mpc) -> Self {
        MpcPolicy { mpc, not_optimal: 0, failures: Vec::new() }
    }
}

impl Policy for MpcPolicy {
    fn act(&mut self, o: &Observation, out: &mut [f64]) {
        match self.mpc.act(o.step, o.obs) {
            Ok(s) => {
                self.not_optimal += usize::from(!s.status.is_safe());
                out.copy_from_slice(&s.p_ess_mw);
            }
            Err(e) => {
                // Idle is inside every bound; the error is told, not hidden.
                eprintln!("mpc: step {}: {e}; the ESS idle this hour", o.step);
                self.failures.push((o.step, e.to_string()));
                out.fill(0.0);
            }
        }
    }
}

/// Uniform within the bounds. The draw depends only on (seed, step), so a restarted or swapped
/// agent process proposes what the first one would have.
pub struct Random {
    pub seed: u64,
}

impl Policy for Random {
    fn act(&mut self, o: &Observation, out: &mut [f64]) {
        let mut rng = step_rng(self.seed, o.step);
        let (lo, hi) = o.bounds();
        for (k, p) in out.iter_mut().enumerate() {
            *p = rng.gen_range(lo[k]..=hi[k]);
        }
    }
}

/// A generator that depends only on (seed, step).
fn step_rng(seed: u64, step: u64) -> ChaCha8Rng {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(step);
    rng
}

/// Every ESS at one of its power bounds of eq. 5–6.
pub enum Bound {
    Charge,
    Discharge,
}

impl Policy for Bound {
    fn act(&mut self, o: &Observation, out: &mut [f64]) {
        let (lo, hi) = o.bounds();
        out.copy_from_slice(match self {
            Bound::Charge => hi,
            Bound::Discharge => lo,
        });
    }
}

/// Each ESS at its charge or its discharge bound, by a fair coin that depends only on (seed, step).
pub struct Extremes {
    pub seed: u64,
}

impl Policy for Extremes {
    fn act(&mut self, o: &Observation, out: &mut [f64]) {
        let mut rng = step_rng(self.seed, o.step);
        let (lo, hi) = o.bounds();
        for (k, p) in out.iter_mut().enumerate() {
            *p = if rng.gen_bool(0.5) { hi[k] } else { lo[k] };
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn obs(price_now: f64, lo: f64, hi: f64) -> (Vec<f64>, ObsLayout) {
        let l = ObsLayout { n_bus: 2, n_ess: 2, n_wt: 0, n_pv: 0 };
        let mut v = vec![0.0; l.len()];
        v[l.p_min()].fill(lo);
        v[l.p_max()].fill(hi);
        v[l.prices()].fill(30.0);
        v[l.prices().start] = price_now;
        (v, l)
    }

    #[test]
    fn rule_charges_cheap_discharges_dear_idles_in_between() {
        let mut r = Rule { margin_gbp_per_mwh: 3.0 };
        let mut out = [9.0; 2];
        for (price, want) in [(10.0, 0.2), (60.0, -0.1), (30.0, 0.0)] {
            let (v, layout) = obs(price, -0.1, 0.2);
            r.act(&Observation { step: 0, obs: &v, layout }, &mut out);
            assert_eq!(out, [want; 2], "price {price}");
        }
    }

    #[test]
    fn random_stays_in_bounds_and_depends_only_on_seed_and_step() {
        let (v, layout) = obs(30.0, -0.1, 0.2);
        let draw = |seed, step| {
            let mut out = [0.0; 2];
            Random { seed }.act(&Observation { step, obs: &v, layout }, &mut out);
            out
        };
        let a = draw(7, 3);
        assert!(a.iter().all(|p| (-0.1..=0.2).contains(p)));
        assert_eq!(a, draw(7, 3));
        assert_ne!(a, draw(7, 4));
        assert_ne!(a, draw(8, 3));
    }

    /// The stress policies sit on the corners of the box: the bounds themselves, and for
    /// `extremes` a mix of both that changes with the step.
    #[test]
    fn stress_policies_propose_the_corners_of_the_feasible_box() {
        let (v, layout) = obs(30.0, -0.1, 0.2);
        let act = |p: &mut dyn Policy, step| {
            let mut out = [0.0; 2];
            p.act(&Observation { step, obs: &v, layout }, &mut out);
            out
        };
        assert_eq!(act(&mut Bound::Charge, 0), [0.2; 2]);
        assert_eq!(act(&mut Bound::Discharge, 0), [-0.1; 2]);
        let draws: Vec<[f64; 2]> = (0..64).map(|t| act(&mut Extremes { seed: 1 }, t)).collect();
        assert!(draws.iter().flatten().all(|&p| p == 0.2 || p == -0.1));
        for corner in [[0.2, 0.2], [0.2, -0.1], [-0.1, 0.2], [-0.1, -0.1]] {
            assert!(draws.contains(&corner), "64 draws reach every corner of a 2-ESS box: {corner:?} missing");
        }
    }

    #[test]
    fn specs_parse_and_name_what_is_wrong() {
        assert_eq!("idle".parse::<Spec>().unwrap(), Spec::Idle);
        assert_eq!("rule:5".parse::<Spec>().unwrap(), Spec::Rule { margin_gbp_per_mwh: 5.0 });
        assert_eq!("random:42".parse::<Spec>().unwrap(), Spec::Random { seed: 42 });
        assert_eq!("extremes:3".parse::<Spec>().unwrap(), Spec::Extremes { seed: 3 });
        assert_eq!("max-charge".parse::<Spec>().unwrap(), Spec::MaxCharge);
        assert!("max-discharge:1".parse::<Spec>().unwrap_err().contains("no parameter"));
        assert!("rule:-1".parse::<Spec>().unwrap_err().contains("margin"));
        assert_eq!("mpc".parse::<Spec>().unwrap(), Spec::Mpc { scenario: None });
        assert!("mpc:no-such.toml".parse::<Spec>().unwrap_err().contains("scenario file"));
        assert!(Spec::Mpc { scenario: None }.build().err().unwrap().to_string().contains("mpc:SCENARIO_FILE"));
        assert!("sac.ckpt".parse::<Spec>().unwrap_err().contains("unknown policy"));
        assert!("int8:no-such-folder".parse::<Spec>().unwrap_err().contains("trained policy folder"));
        let dir = tempfile::tempdir().unwrap();
        let d = dir.path().display();
        assert!(format!("int8:{d}").parse::<Spec>().unwrap_err().contains("not a SAC policy"));
        std::fs::write(dir.path().join("sac.json"), "{}").unwrap();
        assert_eq!(format!("int8:{d}").parse::<Spec>().unwrap(), Spec::Checkpoint(dir.path().to_path_buf(), Precision::Int8));
        assert_eq!(format!("{d}").parse::<Spec>().unwrap(), Spec::Checkpoint(dir.path().to_path_buf(), Precision::F32));
    }
}
