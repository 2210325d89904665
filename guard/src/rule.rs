//! The one guarded step: the switching rule that turns (state, proposal) into the command sent
//! to the grid ([`Guard::decide`]), and the step around it ([`Guard::step`]: decide, commit,
//! the learner's reward). Training, evaluation, the in-process chain, the Python environment and
//! the guard process all step through [`Guard::step_then`], so none of them can drift from the
//! others.

use crate::assess::{Assessment, Assessor};
use crate::fallback::{Answer, Optimiser, SolveInput};
use crate::replica::{Check, Replica};
use sa2co_core::{ExactCheck, Reason, Source};
use sa2co_core::{GuardConfig, Reserve};
use sa2co_sim::env::StepResult;
use sa2co_sim::{PeriodName, Result, Scenario};
use serde::{Deserialize, Serialize};

pub use sa2co_core::Mode;

/// The command for one step and its provenance.
#[derive(Debug, Clone, PartialEq)]
pub struct Decision {
    pub p_ess_mw: Vec<f64>,
    pub source: Source,
    /// Why the agent's proposal was ([`Reason::Safe`]) or was not executed ([`Reason::None`]: unguarded).
    pub reason: Reason,
    /// For [`Source::Hold`] and [`Source::LeastViolation`]: why the optimiser had no safe command.
    pub hold_reason: Reason,
    /// Buses flagged for the agent's proposal ([`Assessment::flagged`]; the exact count when the
    /// verification caught the assessor out).
    pub flagged: usize,
    /// The assessor's verdict against the exact power flow.
    pub exact_check: ExactCheck,
    /// Exact AC power flows run for this decision.
    pub exact_checks: u32,
}

/// What one guarded step did.
#[derive(Debug, Clone)]
pub struct Transition {
    pub decision: Decision,
    /// The grid's step with the decided command, on the guard's replica.
    pub outcome: StepResult,
    /// Eq. 14's reward for the learner. Its violations are the proposal's as the assessor judged
    /// it ([`Decision::flagged`]): if δ counted only the executed command, which the guard has
    /// already made safe, the agent would never learn that its proposal was unsafe. Unguarded,
    /// they are those the executed proposal caused.
    pub reward: f64,
    /// Time the decision took (the rule, its exact checks, the optimiser), ns.
    pub decide_ns: u64,
}

/// The assessor's record over a run: what the exact power flow said of its verdicts.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Record {
    pub decisions: u64,
    /// Exact AC power flows run (assessment, verification, the fallback's checks).
    pub exact_checks: u64,
    /// Proposals the assessor passed and the verification found unsafe (and replaced).
    pub false_negatives_caught: u64,
    /// Proposals the assessor flagged that the exact power flow finds safe: overrides it would not have made.
    pub false_positives: u64,
}

impl Record {
    pub fn add(&mut self, d: &Decision) {
        self.count(Some(d.exact_check), d.exact_checks);
    }

    /// One decision, as a command on the wire reports it (`check` `None`: an unknown code).
    pub fn count(&mut self, check: Option<ExactCheck>, exact_checks: u32) {
        self.decisions += 1;
        self.exact_checks += u64::from(exact_checks);
        self.false_negatives_caught += u64::from(check == Some(ExactCheck::FalseNegative));
        self.false_positives += u64::from(check == Some(ExactCheck::FalsePositive));
    }
}

/// The guard: a replica of the grid, an assessor, how far it trusts it, and its record.
///
/// Vocabulary, here and in the guard process: the assessor *assesses* a proposal
/// ([`Assessor::assess`]); the replica *checks* a command with one exact AC power flow
/// ([`Replica::check`]); the guard *verifies* the command it is about to send (a check), *decides*
/// the step ([`Guard::decide`]: proposal, else optimiser, else hold) and *commits* what the grid
/// executed ([`Guard::commit`]); it *syncs* its replica with each published state.
pub struct Guard<'a> {
    replica: Replica<'a>,
    assessor: Assessor,
    mode: Mode,
    record: Record,
}

impl<'a> Guard<'a> {
    pub fn new(sc: &'a Scenario, period: PeriodName, assessor: Assessor, mode: Mode) -> Result<Self> {
        Ok(Guard { replica: Replica::new(sc, period)?, assessor, mode, record: Record::default() })
    }

    /// The guard a configuration names (its network loaded and checked against `sc`).
    pub fn configured(sc: &'a Scenario, period: PeriodName, cfg: &GuardConfig) -> anyhow::Result<Self> {
        Ok(Guard::new(sc, period, Assessor::from_config(&cfg.assessor, sc)?, cfg.mode)?.with_reserve(cfg.reserve))
    }

    /// The guard with `reserve` held back (none with [`Guard::new`]).
    pub fn with_reserve(mut self, reserve: Reserve) -> Self {
        self.replica = self.replica.with_reserve(reserve);
        self
    }

    pub fn replica(&self) -> &Replica<'a> {
        &self.replica
    }

    pub fn replica_mut(&mut self) -> &mut Replica<'a> {
        &mut self.replica
    }

    pub fn assessor(&self) -> &Assessor {
        &self.assessor
    }

    pub fn assessor_mut(&mut self) -> &mut Assessor {
        &mut self.assessor
    }

    pub fn mode(&self) -> Mode {
        self.mode
    }

    pub fn record(&self) -> &Record {
        &self.record
    }

    /// The switching rule. `proposal` is `None` when the agent missed its deadline.
    pub fn decide(&mut self, proposal: Option<&[f64]>, opt: &mut dyn Optimiser) -> Decision {
        let d = self.decide_step(proposal, opt);
        self.record.add(&d);
        d
    }

    fn decide_step(&mut self, proposal: Option<&[f64]>, opt: &mut dyn Optimiser) -> Decision {
        let mut checks = 0;
        let (a, exact_check) = match (self.mode, proposal) {
            (Mode::Unguarded, Some(p)) => {
                return Decision {
                    p_ess_mw: p.to_vec(),
                    source: Source::Agent,
                    reason: Reason::None,
                    hold_reason: Reason::None,
                    flagged: 0,
                    exact_check: ExactCheck::None,
                    exact_checks: 0,
                }
            }
            (_, None) => (Assessment { reason: Reason::AgentLate, flagged: 0, exact: false }, ExactCheck::None),
            (_, Some(p)) if self.replica.spends_reserve(p) => (Assessment { reason: Reason::Reserve, flagged: 0, exact: false }, ExactCheck::None),
            (mode, Some(p)) => {
                let a = self.assessor.assess(&mut self.replica, p);
                checks += u32::from(a.exact);
                let screened = matches!(a.reason, Reason::Safe | Reason::VoltageLimits) && !a.exact;
                if a.exact {
                    (a, ExactCheck::Judged)
                } else if mode == Mode::Verified && screened {
                    // The network's verdict, set against the exact power flow: a pass is verified
                    // before it is sent; a flag is checked for the record (the override stands).
                    checks += 1;
                    let c = self.replica.check(p);
                    match (a.reason == Reason::Safe, c.safe()) {
                        (true, false) => (Assessment { reason: c.reason, flagged: c.violation.buses, exact: true }, ExactCheck::FalseNegative),
                        (false, true) => (a, ExactCheck::FalsePositive),
                        _ => (a, ExactCheck::Agreed),
                    }
                } else {
                    (a, ExactCheck::None)
                }
            }
        };
        let decision = |p_ess_mw, source, hold_reason, checks| Decision { p_ess_mw, source, reason: a.reason, hold_reason, flagged: a.flagged, exact_check, exact_checks: checks };
        if let (Reason::Safe, Some(p)) = (a.reason, proposal) {
            return decision(p.to_vec(), Source::Agent, Reason::None, checks);
        }
        let input = SolveInput::new(&self.replica, proposal);
        let mut least = match self.solve_checked(opt, &input, &mut checks) {
            Ok(p) => return decision(p, Source::Optimiser, Reason::None, checks),
            Err(l) => l,
        };
        // The reserve never costs a safe hour: with no safe command inside it, ask again without it.
        if self.replica.reserve_binds() {
            let unreserved = SolveInput::with_bounds(&self.replica, proposal, self.replica.env().bounds());
            match self.solve_checked(opt, &unreserved, &mut checks) {
                Ok(p) => return decision(p, Source::Optimiser, Reason::None, checks),
                Err(l) => {
                    if let Some((_, c)) = &l.0 {
                        if least.0.as_ref().is_none_or(|(_, c0)| c.violation.less_harm_than(&c0.violation)) {
                            least = l;
                        }
                    }
                }
            }
        }
        // No safe command from the optimiser: least harm between its command and the hold.
        let (least, hold_reason) = least;
        let (hold, hold_check) = self.replica.hold(&mut checks);
        match least {
            Some((p, c)) if !hold_check.safe() && c.violation.less_harm_than(&hold_check.violation) => decision(p, Source::LeastViolation, hold_reason, checks),
            _ => decision(hold, Source::Hold, hold_reason, checks),
        }
    }

    /// The optimiser's command for `input`, checked by the exact power flow: `Ok` when it is safe;
    /// else its command and check when one was run (for least harm) and why it is not safe.
    #[allow(clippy::type_complexity)]
    fn solve_checked(&mut self, opt: &mut dyn Optimiser, input: &SolveInput, checks: &mut u32) -> std::result::Result<Vec<f64>, (Option<(Vec<f64>, Check)>, Reason)> {
        let answer = opt.solve(input).map(|a| match a {
            Answer::Safe(p) => (p, None),
            Answer::LeastViolation(p, r) => (p, Some(r)),
        });
        match answer {
            Ok((p, _)) if p.len() != input.lo.len() => Err((None, Reason::SolverFailed)),
            Ok((mut p, why)) => {
                // The solver works to its own tolerance; the grid takes the bounds exactly.
                for (x, (lo, hi)) in p.iter_mut().zip(input.lo.iter().zip(&input.hi)) {
                    *x = x.clamp(*lo, *hi);
                }
                *checks += 1;
                let c = self.replica.check(&p);
                if c.safe() {
                    return Ok(p);
                }
                Err((c.ran.then_some((p, c)), why.unwrap_or(c.reason)))
            }
            Err(r) => Err((None, r)),
        }
    }

    /// The one guarded step: the decision, committed to the replica, and the learner's reward.
    pub fn step(&mut self, proposal: Option<&[f64]>, opt: &mut dyn Optimiser) -> Result<Transition> {
        self.step_then(proposal, opt, |_| Ok(()))
    }

    /// [`step`](Self::step) with `execute` called between the decision and the commit: where
    /// the command goes to the grid (the guard process sends it, the in-process chain steps its
    /// simulator), so the replica's power flow is not on the command's path.
    pub fn step_then<E: From<sa2co_sim::SimError>>(
        &mut self,
        proposal: Option<&[f64]>,
        opt: &mut dyn Optimiser,
        execute: impl FnOnce(&Decision) -> std::result::Result<(), E>,
    ) -> std::result::Result<Transition, E> {
        let t0 = std::time::Instant::now();
        let decision = self.decide(proposal, opt);
        let decide_ns = t0.elapsed().as_nanos() as u64;
        execute(&decision)?;
        let outcome = self.commit(&decision.p_ess_mw)?;
        let counted = if self.mode == Mode::Unguarded { outcome.violations } else { decision.flagged };
        let reward = self.replica.env().reward(outcome.hour, outcome.cost_gbp, counted);
        Ok(Transition { decision, outcome, reward, decide_ns })
    }

    /// Steps the replica with the command the simulator is executing.
    pub fn commit(&mut self, p: &[f64]) -> Result<StepResult> {
        self.replica.commit(p)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fallback::{Fallback, LocalSolver};
    use rand::{Rng, SeedableRng};
    use sa2co_sim::Env;

    fn scenario() -> Scenario {
        Scenario::load(&sa2co_sim::data_dir().join("../scenarios/ieee33.toml")).unwrap()
    }

    /// A frozen network (tests/fixtures/README.md).
    fn fixture_network(name: &str, sc: &Scenario) -> Assessor {
        Assessor::load(Some(&sa2co_sim::data_dir().join("../tests/fixtures").join(name)), sc).unwrap()
    }

    /// A frozen network that passes no unsafe full-charge hour.
    fn cautious_network(sc: &Scenario) -> Assessor {
        fixture_network("ieee33-security", sc)
    }

    /// A frozen network known to pass some unsafe full-charge hours: the cautious one passes none
    /// of them, so it cannot show what the verification catches.
    fn fallible_network(sc: &Scenario) -> Assessor {
        fixture_network("ieee33-security-fallible", sc)
    }

    struct Fixed(std::result::Result<Answer, Reason>);
    impl Optimiser for Fixed {
        fn solve(&mut self, _: &SolveInput) -> std::result::Result<Answer, Reason> {
            self.0.clone()
        }
    }

    #[test]
    fn safe_proposals_pass_and_bad_ones_fall_back_with_their_reason() {
        let sc = scenario();
        let mut g = Guard::new(&sc, PeriodName::Test, Assessor::Exact, Mode::Verified).unwrap();
        let n = sc.ess.len();
        let mut none = Fixed(Err(Reason::SolverUnavailable));
        let idle = vec![0.0; n];
        let d = g.decide(Some(&idle), &mut none);
        assert_eq!((d.source, d.reason, d.exact_check, d.exact_checks), (Source::Agent, Reason::Safe, ExactCheck::Judged, 1));

        let mut nan = idle.clone();
        nan[0] = f64::NAN;
        let d = g.decide(Some(&nan), &mut none);
        assert_eq!((d.source, d.reason, d.hold_reason), (Source::Hold, Reason::NotFinite, Reason::SolverUnavailable));
        assert_eq!(d.p_ess_mw, idle);

        // SoE starts at its minimum: no discharge is possible.
        let mut deep = idle.clone();
        deep[0] = -0.01;
        assert_eq!(g.replica_mut().check(&deep).reason, Reason::OutOfBounds);
        assert_eq!(g.replica_mut().check(&idle[..1]).reason, Reason::OutOfBounds);

        let d = g.decide(None, &mut Fixed(Ok(Answer::Safe(vec![1e-12; n]))));
        assert_eq!((d.source, d.reason), (Source::Optimiser, Reason::AgentLate));
        // An optimiser answer outside the bounds is clamped into them, then checked.
        let d = g.decide(None, &mut Fixed(Ok(Answer::Safe(vec![-1.0; n]))));
        assert_eq!((d.source, d.p_ess_mw), (Source::Optimiser, idle.clone()));
        assert_eq!(g.record().decisions, 4);
    }

    /// At the first hour where charging every ESS at full power breaks V_min (an evening of the
    /// training period), both fallbacks give a safe command, and `project`'s is the closer one to
    /// the proposal (it minimises exactly that distance), while `cost`'s is the cheaper one.
    #[test]
    fn project_fallback_stays_closest_to_the_proposal() {
        let sc = scenario();
        let mut g = Guard::new(&sc, PeriodName::Train, Assessor::Exact, Mode::Verified).unwrap();
        let idle = vec![0.0; sc.ess.len()];
        let full = |g: &Guard| -> Vec<f64> { g.replica().env().bounds().iter().map(|b| b.1).collect() };
        while {
            let p = full(&g);
            g.replica_mut().check(&p).safe()
        } {
            g.commit(&idle).unwrap();
        }
        let full = full(&g);
        let mut cost = LocalSolver::with_fallback(&sc, Fallback::Cost).unwrap();
        let mut project = LocalSolver::with_fallback(&sc, Fallback::Project).unwrap();
        let dc = g.decide(Some(&full), &mut cost);
        let dp = g.decide(Some(&full), &mut project);
        assert_eq!((dc.source, dp.source, dc.reason), (Source::Optimiser, Source::Optimiser, Reason::VoltageLimits));
        let dist = |p: &[f64]| p.iter().zip(&full).map(|(a, b)| (a - b).powi(2)).sum::<f64>();
        assert!(dist(&dp.p_ess_mw) <= dist(&dc.p_ess_mw) + 1e-9, "project {:?} vs cost {:?}", dp.p_ess_mw, dc.p_ess_mw);
        assert!(dist(&dp.p_ess_mw) > 0.0);
        let mut hour_cost = |p: &[f64]| {
            assert!(g.replica_mut().check(p).safe(), "{p:?} is safe by the exact power flow");
            let r = g.replica();
            sa2co_sim::env::hour_cost(sc.tariff.grid_price_gbp_per_mwh, r.env().solution().slack_p_mw, r.env().price(), p)
        };
        let (c_cost, c_project) = (hour_cost(&dc.p_ess_mw), hour_cost(&dp.p_ess_mw));
        assert!(c_cost <= c_project + 1e-6, "cost fallback {c_cost} £ vs project {c_project} £");
    }

    /// ieee33 with its loads × 1.3 over the test period, every ESS charging at full power: in the
    /// hours where no command is safe, the executed command must put the grid no further outside
    /// its limits than idling would (the largest violation first, then the total), judged by a
    /// fresh environment stepped alongside; and the least-violation command must be used in some
    /// of them, each time strictly better than idle.
    #[test]
    fn with_no_safe_command_the_guard_does_least_harm() {
        let sc = scenario().with_stress(1.3, 1.0).unwrap();
        let mut g = Guard::new(&sc, PeriodName::Test, Assessor::Exact, Mode::Verified).unwrap();
        let mut opt = LocalSolver::new(&sc).unwrap();
        let mut env = Env::new(&sc, PeriodName::Test).unwrap();
        let idle = vec![0.0; sc.ess.len()];
        let (mut no_safe, mut least, mut better) = (0, 0, 0);
        while !env.done() {
            let full: Vec<f64> = env.bounds().iter().map(|b| b.1).collect();
            let d = g.decide(Some(&full), &mut opt);
            let idle_v = sc.limits.violation(&env.power_flow(&idle).unwrap().vm_pu);
            let done_v = sc.limits.violation(&env.power_flow(&d.p_ess_mw).unwrap().vm_pu);
            if matches!(d.source, Source::Hold | Source::LeastViolation) && done_v.buses > 0 {
                no_safe += 1;
                assert!(!idle_v.less_harm_than(&done_v), "hour {}: {:?} executed {done_v:?}, idle {idle_v:?}", env.hour(), d.source);
            }
            if d.source == Source::LeastViolation {
                least += 1;
                better += usize::from(done_v.less_harm_than(&idle_v));
                assert_ne!(d.hold_reason, Reason::None);
            }
            env.step(&d.p_ess_mw).unwrap();
            g.commit(&d.p_ess_mw).unwrap();
        }
        assert!(least > 0 && no_safe >= least, "hours with no safe command {no_safe}, least-violation commands {least}");
        assert_eq!(better, least, "every least-violation command does less harm than idle");
    }

    /// Runs August of the test period (`load` × the loads) behind the exact guard, with an agent
    /// that charges every ESS at full power from 00:00 to 05:59 UTC and discharges at full power
    /// in every other hour. Returns (bus-hours below V_min, depth p.u.·h) as a fresh environment
    /// stepped alongside measures them, checking on the way that no agent command left an ESS
    /// below the reserve's floor computed here from that environment's own idle and
    /// full-discharge power flows, and the decisions.
    fn night_charger(load: f64, reserve: Reserve) -> ((usize, f64), Vec<Decision>) {
        let mut sc = scenario().with_stress(load, 1.0).unwrap();
        let day = |d: &str| chrono::NaiveDate::parse_from_str(d, "%Y-%m-%d").unwrap();
        sc.test = sa2co_sim::Period { first: day("2020-08-01"), last: day("2020-08-30") };
        let mut g = Guard::new(&sc, PeriodName::Test, Assessor::Exact, Mode::Verified).unwrap().with_reserve(reserve);
        let mut opt = LocalSolver::new(&sc).unwrap();
        let mut env = Env::new(&sc, PeriodName::Test).unwrap();
        let (vmin, idle) = (sc.limits.vmin_pu, vec![0.0; sc.ess.len()]);
        let full: Vec<f64> = sc.ess.iter().map(|e| -e.p_max_mw).collect();
        let lowest = |env: &mut Env, p: &[f64]| env.power_flow(p).unwrap().vm_pu.iter().copied().fold(f64::INFINITY, f64::min);
        let (mut need, mut seen) = ([0.0f64; 24], (0, 0.0));
        let mut decisions = Vec::new();
        while !env.done() {
            let t = env.hour();
            let bounds = env.bounds();
            let p: Vec<f64> = bounds.iter().map(|&(lo, hi)| if t % 24 < 6 { hi } else { lo }).collect();
            let d = g.decide(Some(&p), &mut opt);
            // This hour's need, as the rule states it: the share of full discharge that lifts the
            // idle feeder's lowest voltage to V_min, linear between the two power flows.
            let (v0, v1) = (lowest(&mut env, &idle), lowest(&mut env, &full));
            let this_need = if v0 >= vmin {
                0.0
            } else if v1 > v0 {
                ((vmin - v0) / (v1 - v0)).min(1.0)
            } else {
                1.0
            };
            // The floor after this hour: the next run of hours short the last time they went by.
            let ahead: Vec<f64> = (1..24).map(|h| need[(t + h) % 24]).collect();
            let run: f64 = ahead.iter().skip_while(|&&n| need[t % 24] == 0.0 && n == 0.0).take_while(|&&n| n > 0.0).sum();
            let soe_before = env.soe().to_vec();
            let r = env.step(&d.p_ess_mw).unwrap();
            if reserve == Reserve::Persistence && d.source == Source::Agent && run > 0.0 {
                for ((e, &soe), &before) in sc.ess.iter().zip(env.soe()).zip(&soe_before) {
                    // Below the floor already, an ESS may only not discharge.
                    let floor = (e.soe_min + run * e.p_max_mw / (e.eta_dis * e.e_mwh)).min(e.soe_max);
                    assert!(soe >= floor.min(before) - 1e-9, "hour {t}: {} left at SoE {soe}, below the floor {floor}", e.name);
                }
            }
            need[t % 24] = this_need;
            seen = (seen.0 + r.violations, seen.1 + r.below_pu);
            g.commit(&d.p_ess_mw).unwrap();
            decisions.push(d);
        }
        (seen, decisions)
    }

    /// With the loads × 1.3, August's evenings are short of voltage. An agent that discharges
    /// whenever it may empties the ESS before them; behind the reserve, the energy the idle feeder
    /// needed the day before is still there, and the feeder spends fewer bus-hours and less depth
    /// below V_min. At the scenario's own loads the idle feeder is never short, and the reserve
    /// changes no decision.
    #[test]
    fn the_reserve_keeps_energy_for_the_hours_that_were_short() {
        let ((bus_h, depth), with) = night_charger(1.3, Reserve::Persistence);
        let ((bus_h0, depth0), _) = night_charger(1.3, Reserve::Off);
        assert!(with.iter().any(|d| d.reason == Reason::Reserve), "the reserve refused nothing");
        assert!(bus_h < bus_h0 && depth < depth0, "with the reserve {bus_h} bus-h, {depth} p.u.·h; without {bus_h0}, {depth0}");
        let (_, plain) = night_charger(1.0, Reserve::Persistence);
        let (_, off) = night_charger(1.0, Reserve::Off);
        assert!(plain.iter().map(|d| &d.p_ess_mw).eq(off.iter().map(|d| &d.p_ess_mw)));
    }

    #[test]
    fn the_replica_refuses_a_diverged_grid() {
        let sc = scenario();
        let mut r = Replica::new(&sc, PeriodName::Test).unwrap();
        let mut obs = r.env().observation();
        r.sync(&obs).unwrap();
        obs[3] += 1e-12;
        assert!(r.sync(&obs).unwrap_err().to_string().contains("diverged"));
    }

    /// With a band wider than any voltage can lie from a limit, the hybrid guard judges every
    /// proposal by the exact power flow, so its verdicts and counts are the exact assessor's.
    #[test]
    fn a_wide_hybrid_band_is_the_exact_power_flow() {
        let sc = scenario();
        let mut hybrid = cautious_network(&sc).with_exact_band(Some(1.0)).unwrap();
        let mut exact = Assessor::Exact;
        let mut replica = Replica::new(&sc, PeriodName::Train).unwrap();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let mut unsafe_seen = 0;
        for _ in 0..120 {
            let bounds = replica.env().bounds();
            for _ in 0..4 {
                let p: Vec<f64> = bounds.iter().map(|&(lo, hi)| if rng.gen_bool(0.3) { hi } else { rng.gen_range(lo..=hi) }).collect();
                let v = exact.assess(&mut replica, &p);
                assert_eq!(hybrid.assess(&mut replica, &p), v);
                assert!(v.exact);
                unsafe_seen += usize::from(v.reason != Reason::Safe);
            }
            replica.commit(&vec![0.0; bounds.len()]).unwrap();
        }
        assert!(unsafe_seen > 0, "the draws include unsafe proposals");
    }

    /// Every ESS charging at full power each hour of the test period, judged by a fallible
    /// security network ([`fallible_network`]). Independently of the guard, the network's verdict and the exact power
    /// flow are computed for each hour's proposal on the guard's own trajectory. The verified
    /// guard must execute nothing unsafe and count as caught exactly the hours the network passes
    /// and the power flow refuses (and as false positives those it flags and the power flow
    /// passes); the paper's mode executes exactly those false negatives.
    #[test]
    fn verification_catches_what_the_network_lets_through() {
        let sc = scenario();
        // Eq. 26 empties the ESS after an override, so full charge keeps meeting the limits on
        // the guard's trajectory; a projection would stay just inside them.
        let mut opt = LocalSolver::with_fallback(&sc, Fallback::Cost).unwrap();
        let mut net = fallible_network(&sc);
        let hours = Replica::new(&sc, PeriodName::Test).unwrap().env().hours();
        for mode in [Mode::Verified, Mode::Paper] {
            let mut g = Guard::new(&sc, PeriodName::Test, fallible_network(&sc), mode).unwrap();
            let (mut fns, mut fps, mut exact_unsafe, mut executed_unsafe) = (0, 0, 0, 0);
            for _ in 0..hours {
                let full: Vec<f64> = g.replica().env().bounds().iter().map(|b| b.1).collect();
                let exact_safe = g.replica_mut().check(&full).safe();
                let net_safe = net.assess(g.replica_mut(), &full).reason == Reason::Safe;
                fns += usize::from(net_safe && !exact_safe);
                fps += usize::from(!net_safe && exact_safe);
                exact_unsafe += usize::from(!exact_safe);
                let d = g.decide(Some(&full), &mut opt);
                if mode == Mode::Paper && d.source == Source::Agent {
                    assert_eq!(d.exact_checks, 0, "the paper's mode runs no exact power flow on a proposal it passes");
                }
                executed_unsafe += usize::from(g.commit(&d.p_ess_mw).unwrap().violations > 0);
            }
            assert!(exact_unsafe > 0 && fns > 0, "{mode:?}: full charge breaks a limit in some hours ({exact_unsafe}), and the network passes some of them ({fns})");
            let r = *g.record();
            assert_eq!(r.decisions, hours as u64);
            match mode {
                Mode::Verified => {
                    assert_eq!(executed_unsafe, 0, "the verified guard executed an unsafe command");
                    assert_eq!((r.false_negatives_caught as usize, r.false_positives as usize), (fns, fps));
                    assert!(r.exact_checks >= r.decisions, "every proposal the network screens is verified");
                }
                _ => {
                    assert_eq!(executed_unsafe, fns, "the paper's mode executes the network's false negatives, and nothing else unsafe");
                    assert_eq!((r.false_negatives_caught, r.false_positives), (0, 0), "no exact check, no record");
                }
            }
        }
    }
}
