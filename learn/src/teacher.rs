//! Learning from a teacher: the actor imitates model-predictive control on the training days,
//! by DAgger (Ross, Gordon and Bagnell 2011). Round 0 rolls the teacher itself out; every later
//! round rolls out the actor trained so far, behind the guard, and asks the teacher what it would
//! have commanded in each state the actor reached. The actor is fitted to every label gathered so
//! far (behaviour cloning, mean squared error of its mean action in [−1, 1]).
//!
//! The teacher is [`Mpc`], a function of the observations it was shown, so labelling a state the
//! learner visited is only a solve: nothing of the future is used, and the deployed actor never
//! calls it. Each rollout is one *situation*: the training period with its load and renewables
//! scaled, and a random initial SoE, so the actor sees more than the 20 days hold. Only the
//! training period is read; the seeded draws make a run repeatable.

use crate::sac::Sac;
use anyhow::{Context, Result};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use sa2co_agent::policy::Trained;
use sa2co_agent::train::SacConfig;
use sa2co_agent::{action_to_power, power_to_action};
use sa2co_guard::{Assessor, Fallback, Guard, LocalSolver, Mode};
use sa2co_sim::{Env, Period, PeriodName, Scenario};
use sa2co_solver::mpc::Mpc;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::time::Instant;
use tch::Tensor;

/// How the teacher is imitated; the ranges say which situations the actor is shown.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TeacherConfig {
    /// DAgger rounds after the teacher's own (round 0).
    pub rounds: usize,
    /// Situations rolled out per round.
    pub situations: usize,
    /// Passes over all labels gathered so far, after each round.
    pub epochs: usize,
    pub batch: usize,
    pub lr: f64,
    /// Load and renewable multipliers are drawn uniformly from these ranges (the first situation
    /// of every round is the training period as it is).
    pub load_scale: (f64, f64),
    pub renewable_scale: (f64, f64),
    /// The energy prices C_e are multiplied by a factor drawn from this range (C_r kept): the
    /// training days at other seasons' price levels. (1, 1), the default, draws nothing.
    #[serde(default = "unit_range", skip_serializing_if = "is_unit_range")]
    pub price_scale: (f64, f64),
    /// Situations after the first take a window of the training period's length from every day
    /// between the training period's start and the test period's (see [`history`]), so that the
    /// actor sees the seasons a dispatcher deployed at the test period's start has lived through.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub history: bool,
    /// Threads that roll out and label situations at once.
    pub threads: usize,
}

fn unit_range() -> (f64, f64) {
    (1.0, 1.0)
}

fn is_unit_range(r: &(f64, f64)) -> bool {
    *r == unit_range()
}

impl Default for TeacherConfig {
    fn default() -> Self {
        TeacherConfig {
            rounds: 4,
            situations: 8,
            epochs: 30,
            batch: 256,
            lr: 1e-3,
            load_scale: (0.8, 1.4),
            renewable_scale: (0.5, 1.5),
            price_scale: unit_range(),
            history: false,
            threads: 2,
        }
    }
}

/// One rollout's conditions: the training period (or a window of the history) stressed, from an
/// initial SoE.
#[derive(Debug, Clone, PartialEq)]
pub struct Situation {
    pub load_scale: f64,
    pub renewable_scale: f64,
    pub price_scale: f64,
    pub soe_init: Vec<f64>,
    /// The days rolled out in place of the training period's, when drawn from the history.
    pub days: Option<Period>,
}

/// The days teaching may draw from with [`TeacherConfig::history`]: from the training period's
/// first day to two days before the test period's, so that not even the price look-ahead past a
/// window's end reads a test hour. The validation days must lie outside them (they choose what
/// ships), and the test period must come after training.
pub fn history(sc: &Scenario) -> Result<Period> {
    let (train, test) = (sc.train, sc.test);
    let last = test.first - chrono::Days::new(2);
    anyhow::ensure!(
        last >= train.last,
        "{}: teaching from the history needs the test period ({} .. {}) to start at least two days after the training period ends ({})",
        sc.file,
        test.first,
        test.last,
        train.last
    );
    let pool = Period { first: train.first, last };
    if let Some(v) = sc.validation {
        anyhow::ensure!(
            v.last < pool.first || v.first > pool.last,
            "{}: the validation period ({} .. {}) lies in the days teaching would draw from ({} .. {}); it must stay held out",
            sc.file,
            v.first,
            v.last,
            pool.first,
            pool.last
        );
    }
    Ok(pool)
}

impl Situation {
    /// The scenario as this situation sees it.
    pub fn scenario(&self, sc: &Scenario) -> Result<Scenario> {
        let mut s = sc.clone().with_stress(self.load_scale, self.renewable_scale)?;
        s.scaling.price_scale *= self.price_scale;
        for (e, &soe) in s.ess.iter_mut().zip(&self.soe_init) {
            e.soe_init = soe;
        }
        if let Some(days) = self.days {
            s.train = days;
        }
        Ok(s)
    }

    /// Situation `i` of a round: the first is the training period as it is.
    fn draw(sc: &Scenario, cfg: &TeacherConfig, pool: Option<Period>, i: usize, rng: &mut ChaCha8Rng) -> Result<Self> {
        if i == 0 {
            return Ok(Situation { load_scale: 1.0, renewable_scale: 1.0, price_scale: 1.0, soe_init: sc.ess.iter().map(|e| e.soe_init).collect(), days: None });
        }
        // A degenerate range draws nothing, so a run without price scaling sees the situations it did before there was one.
        let mut u = |(lo, hi): (f64, f64)| if hi > lo { rng.gen_range(lo..=hi) } else { lo };
        let (load_scale, renewable_scale, price_scale) = (u(cfg.load_scale), u(cfg.renewable_scale), u(cfg.price_scale));
        let soe_init = sc.ess.iter().map(|e| rng.gen_range(e.soe_min..=e.soe_max)).collect();
        // Drawn last, so that a run without the history draws what it did before there was one.
        let days = pool.map(|p| window(sc, p, rng)).transpose()?;
        Ok(Situation { load_scale, renewable_scale, price_scale, soe_init, days })
    }
}

/// A window of the training period's length from `pool`, drawn again while its series has a
/// gap (a missing price, such as the hour the clocks skip in spring): the first draw is kept
/// whenever it is whole, so a run's stored rounds are drawn as they were.
fn window(sc: &Scenario, pool: Period, rng: &mut ChaCha8Rng) -> Result<Period> {
    let n = sc.train.days() as u64;
    let mut gap = String::new();
    for _ in 0..100 {
        let first = pool.first + chrono::Days::new(rng.gen_range(0..=pool.days() as u64 - n));
        let w = Period { first, last: first + chrono::Days::new(n - 1) };
        match (Scenario { train: w, ..sc.clone() }).profile(PeriodName::Train) {
            Ok(_) => return Ok(w),
            Err(e) => gap = e.to_string(),
        }
    }
    anyhow::bail!("{}: 100 windows drawn from {} .. {} all had gaps in the series, the last: {gap}", sc.file, pool.first, pool.last)
}

/// The states of one rollout and the teacher's action in each, in [−1, 1] per ESS.
#[derive(Default)]
pub struct Labels {
    pub obs: Vec<Vec<f64>>,
    pub action: Vec<Vec<f64>>,
    /// States the teacher could not label (its solve failed): left out.
    pub unlabelled: usize,
    /// Executed hours with a bus outside the limits (the guard's least harm included).
    pub unsafe_executed: usize,
}

/// Rolls one situation out for the training period: `actor` proposes (the teacher when `None`),
/// the guard (exact, verified) decides, and the teacher labels every state.
pub fn rollout(sc: &Scenario, mut actor: Option<&mut Trained>) -> Result<Labels> {
    let mut guard = Guard::new(sc, PeriodName::Train, Assessor::Exact, Mode::Verified)?;
    // Eq. 26's fallback, as the stored rounds were labelled behind.
    let mut opt = LocalSolver::with_fallback(sc, Fallback::Cost).map_err(|e| anyhow::anyhow!("setting up the optimiser: {e}"))?;
    let mut mpc = Mpc::for_scenario(sc)?;
    let (mut obs, mut a, mut p) = (Vec::new(), vec![0.0; sc.ess.len()], vec![0.0; sc.ess.len()]);
    let mut out = Labels::default();
    let mut step = 0u64;
    while !guard.replica().env().done() {
        let env = guard.replica().env();
        env.observe(&mut obs);
        let bounds = env.bounds();
        let teacher = match mpc.act(step, &obs) {
            Ok(s) => Some(s.p_ess_mw),
            Err(_) => None,
        };
        match &teacher {
            Some(t) => {
                out.obs.push(obs.clone());
                out.action.push(t.iter().zip(&bounds).map(|(&x, &(lo, hi))| power_to_action(x, lo, hi)).collect());
            }
            None => out.unlabelled += 1,
        }
        match (actor.as_deref_mut(), &teacher) {
            (Some(act), _) => {
                act.mean_action(&obs, &mut a);
                for (k, x) in p.iter_mut().enumerate() {
                    *x = action_to_power(a[k], bounds[k].0, bounds[k].1);
                }
            }
            (None, Some(t)) => p.copy_from_slice(t),
            (None, None) => p.fill(0.0),
        }
        let s = guard.step(Some(&p), &mut opt)?;
        out.unsafe_executed += usize::from(s.outcome.violations > 0);
        step += 1;
    }
    Ok(out)
}

/// Each round's labels, one safetensors file a round (`round-NN.safetensors`, written
/// atomically), so that a run stopped in a later round resumes without labelling again: the
/// teacher's solves are nearly all of teaching's time. Rounds read back are fitted again, which
/// gives the same actor bit for bit (the fits are seeded and single-threaded).
pub struct LabelStore(PathBuf);

impl LabelStore {
    /// The labels of `dir` (created when missing); temporaries a killed writer left are removed.
    pub fn open(dir: &Path) -> Result<LabelStore> {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
        sa2co_store::atomic::remove_stale(dir).with_context(|| format!("cleaning {}", dir.display()))?;
        Ok(LabelStore(dir.to_path_buf()))
    }

    fn path(&self, round: usize) -> PathBuf {
        self.0.join(format!("round-{round:02}.safetensors"))
    }

    /// The rounds already labelled, counted from 0 without a gap.
    pub fn rounds(&self) -> usize {
        (0..).take_while(|&r| self.path(r).is_file()).count()
    }

    /// `label_s`: how long the labelling took, kept so that a resumed run reports it.
    fn save(&self, round: usize, labels: &[Labels], label_s: f64) -> Result<()> {
        let flat = |v: &dyn Fn(&Labels) -> &Vec<Vec<f64>>| -> Vec<f64> { labels.iter().flat_map(|l| v(l).iter().flatten().copied()).collect() };
        let counts: Vec<i64> = labels
            .iter()
            .flat_map(|l| {
                [l.obs.len() as i64, l.obs.first().map_or(0, Vec::len) as i64, l.action.first().map_or(0, Vec::len) as i64, l.unlabelled as i64, l.unsafe_executed as i64]
            })
            .collect();
        let named = [
            ("action", Tensor::from_slice(&flat(&|l| &l.action))),
            ("counts", Tensor::from_slice(&counts)),
            ("label_s", Tensor::from_slice(&[label_s])),
            ("obs", Tensor::from_slice(&flat(&|l| &l.obs))),
        ];
        let path = self.path(round);
        // Its error names the file.
        Ok(sa2co_store::atomic::write_with(&path, |tmp| Tensor::write_safetensors(&named, tmp))?)
    }

    /// The round's labels and how long they took to make.
    fn load(&self, round: usize) -> Result<Option<(Vec<Labels>, f64)>> {
        let path = self.path(round);
        if !path.is_file() {
            return Ok(None);
        }
        let bad = |what: String| anyhow::anyhow!("{}: {what}", path.display());
        let named: std::collections::HashMap<String, Tensor> = Tensor::read_safetensors(&path).map_err(|e| bad(e.to_string()))?.into_iter().collect();
        let get = |k: &str| named.get(k).ok_or_else(|| bad(format!("no tensor '{k}'")));
        let counts = Vec::<i64>::try_from(get("counts")?)?;
        let (obs, action) = (Vec::<f64>::try_from(get("obs")?)?, Vec::<f64>::try_from(get("action")?)?);
        let (mut o, mut a) = (obs.as_slice(), action.as_slice());
        let mut out = Vec::new();
        for c in counts.chunks(5) {
            let &[n, od, ad, unlabelled, unsafe_executed] = c else { return Err(bad(format!("'counts' has {} values, not 5 a situation", counts.len()))) };
            let (n, od, ad) = (n as usize, od as usize, ad as usize);
            if o.len() < n * od || a.len() < n * ad {
                return Err(bad(format!("fewer values than 'counts' says ({n} states of {od} and {ad})")));
            }
            let rows = |x: &mut &[f64], d: usize| -> Vec<Vec<f64>> {
                let (head, tail) = x.split_at(n * d);
                *x = tail;
                head.chunks(d.max(1)).take(n).map(<[f64]>::to_vec).collect()
            };
            out.push(Labels { obs: rows(&mut o, od), action: rows(&mut a, ad), unlabelled: unlabelled as usize, unsafe_executed: unsafe_executed as usize });
        }
        if !o.is_empty() || !a.is_empty() {
            return Err(bad("more values than 'counts' says".into()));
        }
        let label_s = Vec::<f64>::try_from(get("label_s")?)?.first().copied().ok_or_else(|| bad("'label_s' is empty".into()))?;
        Ok(Some((out, label_s)))
    }
}

/// What one round did.
#[derive(Debug, Clone, Serialize)]
pub struct RoundReport {
    pub round: usize,
    /// The labels were read from the run's label store, not made again (`label_s` is then the
    /// time they took when they were made).
    pub stored: bool,
    pub labels: usize,
    pub unlabelled: usize,
    pub unsafe_executed: usize,
    /// Mean squared error of the actor against every label so far, after fitting.
    pub fit_mse: f64,
    pub label_s: f64,
    pub fit_s: f64,
}

/// DAgger from the MPC teacher: returns the fitted actor (a [`Sac`] whose critics are untrained)
/// and each round's report. `on_round` is told after every round.
/// With `store`, rounds it holds are read instead of labelled, and new rounds are kept in it.
pub fn imitate(
    sc: &Scenario,
    sac_cfg: SacConfig,
    cfg: &TeacherConfig,
    seed: u64,
    store: Option<&LabelStore>,
    mut on_round: impl FnMut(&RoundReport),
) -> Result<(Sac, Vec<RoundReport>)> {
    tch::manual_seed(seed as i64);
    let env = Env::new(sc, PeriodName::Train)?;
    let mut sac = Sac::new(env.layout().len(), sc.ess.len(), SacConfig { lr_actor: cfg.lr, ..sac_cfg })?;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let pool = cfg.history.then(|| history(sc)).transpose()?;
    let (mut obs, mut act) = (Vec::<Vec<f64>>::new(), Vec::<Vec<f64>>::new());
    let mut reports = Vec::new();
    for round in 0..=cfg.rounds {
        let t0 = Instant::now();
        let situations: Vec<Situation> = (0..cfg.situations.max(1)).map(|i| Situation::draw(sc, cfg, pool, i, &mut rng)).collect::<Result<_>>()?;
        let stored = store.map(|s| s.load(round)).transpose()?.flatten();
        let from_store = stored.is_some();
        let (labels, label_s) = match stored {
            Some(l) => l,
            None => {
                let actor = (round > 0).then(|| sac.policy()).transpose()?;
                let l = label_all(sc, &situations, actor.as_ref(), cfg.threads)?;
                let label_s = t0.elapsed().as_secs_f64();
                if let Some(s) = store {
                    s.save(round, &l, label_s)?;
                }
                (l, label_s)
            }
        };
        let fits = labels.len() == situations.len() && labels.iter().all(|l| l.obs.iter().all(|o| o.len() == sac.obs_dim) && l.action.iter().all(|a| a.len() == sac.act_dim));
        anyhow::ensure!(fits, "round {round}: the stored labels are not of this run's {} situations of {} observations and {} ESS", situations.len(), sac.obs_dim, sac.act_dim);
        let (mut n, mut unlabelled, mut unsafe_executed) = (0, 0, 0);
        for l in labels {
            n += l.obs.len();
            unlabelled += l.unlabelled;
            unsafe_executed += l.unsafe_executed;
            for o in &l.obs {
                sac.norm.update(o);
            }
            obs.extend(l.obs);
            act.extend(l.action);
        }
        let t1 = Instant::now();
        let fit_mse = fit(&mut sac, &obs, &act, cfg, &mut rng);
        let r = RoundReport { round, stored: from_store, labels: n, unlabelled, unsafe_executed, fit_mse, label_s, fit_s: t1.elapsed().as_secs_f64() };
        on_round(&r);
        reports.push(r);
    }
    Ok((sac, reports))
}

/// Rolls out and labels `situations` on `threads` threads, each with its own grid, guard and
/// teacher; the results come back in the situations' order, so the run does not depend on timing.
fn label_all(sc: &Scenario, situations: &[Situation], actor: Option<&Trained>, threads: usize) -> Result<Vec<Labels>> {
    let threads = threads.clamp(1, situations.len().max(1));
    let mut slots: Vec<Option<Result<Labels>>> = (0..situations.len()).map(|_| None).collect();
    std::thread::scope(|s| {
        let chunks: Vec<_> = slots.chunks_mut(situations.len().div_ceil(threads)).zip(situations.chunks(situations.len().div_ceil(threads))).collect();
        for (out, sits) in chunks {
            let mut actor = actor.cloned();
            s.spawn(move || {
                for (slot, sit) in out.iter_mut().zip(sits) {
                    *slot = Some(sit.scenario(sc).and_then(|s| rollout(&s, actor.as_mut())).with_context(|| format!("situation {sit:?}")));
                }
            });
        }
    });
    slots.into_iter().map(|s| s.expect("every situation is rolled out")).collect()
}

/// Fits the actor's mean action to the labels for `cfg.epochs` passes; the mean squared error over all of them after.
fn fit(sac: &mut Sac, obs: &[Vec<f64>], act: &[Vec<f64>], cfg: &TeacherConfig, rng: &mut ChaCha8Rng) -> f64 {
    let n = obs.len();
    if n == 0 {
        return f64::NAN;
    }
    let mut x = Vec::with_capacity(n * sac.obs_dim);
    let mut row = Vec::new();
    for o in obs {
        sac.norm.apply(o, &mut row);
        x.extend_from_slice(&row);
    }
    let y: Vec<f32> = act.iter().flatten().map(|&a| a as f32).collect();
    let mut order: Vec<usize> = (0..n).collect();
    for _ in 0..cfg.epochs {
        for i in (1..n).rev() {
            order.swap(i, rng.gen_range(0..=i));
        }
        for chunk in order.chunks(cfg.batch.max(1)) {
            let bx: Vec<f32> = chunk.iter().flat_map(|&i| x[i * sac.obs_dim..(i + 1) * sac.obs_dim].iter().copied()).collect();
            let by: Vec<f32> = chunk.iter().flat_map(|&i| y[i * sac.act_dim..(i + 1) * sac.act_dim].iter().copied()).collect();
            sac.imitate(&bx, &by);
        }
    }
    sac.imitation_mse(&x, &y)
}

#[cfg(test)]
mod tests {
    use super::*;
    use chrono::NaiveDate;

    fn ieee33() -> Scenario {
        Scenario::load(&sa2co_sim::data_dir().join("../scenarios/ieee33.toml")).unwrap()
    }

    /// The history's windows are of the training period's length, lie between its first day and
    /// two days before the test period (ieee33: 2019-09-21 .. 2020-04-11), never touch the
    /// validation or test days, reach across the seasons, and the rolled-out scenario reads the
    /// series at the drawn days.
    #[test]
    fn history_windows_stay_before_the_test_period() {
        let sc = ieee33();
        let day = |s: &str| NaiveDate::parse_from_str(s, "%Y-%m-%d").unwrap();
        let pool = history(&sc).unwrap();
        assert_eq!((pool.first, pool.last), (day("2019-09-21"), day("2020-04-11")));
        let cfg = TeacherConfig { history: true, ..TeacherConfig::default() };
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let windows: Vec<Period> = (1..200).map(|i| Situation::draw(&sc, &cfg, Some(pool), i, &mut rng).unwrap().days.unwrap()).collect();
        let (val, test) = (sc.validation.unwrap(), sc.test);
        for w in &windows {
            assert_eq!(w.days(), 20);
            assert!(w.first >= day("2019-09-21") && w.last <= day("2020-04-11"), "{w:?}");
            assert!(w.last < test.first && (w.first > val.last || w.last < val.first));
        }
        assert!(windows.iter().any(|w| w.first < day("2019-10-15")) && windows.iter().any(|w| w.last > day("2020-03-15")));
        // The series has no price at 02:00 and 03:00 UTC on 2020-03-29 (the clocks' change): no
        // window holds that day, nor ends the day before (its price look-ahead would read it).
        assert!(windows.iter().all(|w| w.last < day("2020-03-28")), "{windows:?}");
        assert!(windows.iter().any(|w| w.last > day("2020-03-20")));
        let first = Situation::draw(&sc, &cfg, Some(pool), 0, &mut rng).unwrap();
        assert_eq!(first.days, None, "the first situation is the training period as it is");
        let w = windows[0];
        let s = Situation { days: Some(w), ..first }.scenario(&sc).unwrap();
        let (rolled, direct) = (s.profile(PeriodName::Train).unwrap(), sc.series.window(w.start(), w.hours()).unwrap());
        assert_eq!(rolled.window.price[..w.hours()], direct.price[..]);
    }

    /// A validation period inside the history would be trained on and then choose what ships:
    /// refused, by name.
    #[test]
    fn history_refuses_to_swallow_the_validation_days() {
        let mut sc = ieee33();
        let day = |s: &str| NaiveDate::parse_from_str(s, "%Y-%m-%d").unwrap();
        sc.validation = Some(Period { first: day("2019-12-01"), last: day("2019-12-20") });
        let err = history(&sc).unwrap_err().to_string();
        assert!(err.contains("validation period (2019-12-01 .. 2019-12-20)"), "{err}");
    }
}
