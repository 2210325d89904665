//! A policy network that outputs NaN or inf: its proposal is refused before any assessment, the
//! step falls back to the optimiser, and what executes is finite and inside the limits.

use sa2co_agent::policy::{Observation, Spec};
use sa2co_agent::train::SacConfig;
use sa2co_core::{Reason, Source};
use sa2co_guard::{Assessor, Guard, LocalSolver, Mode};
use sa2co_learn::sac::Sac;
use sa2co_sim::{PeriodName, Scenario};

#[test]
fn a_broken_actor_is_caught_by_the_guard() {
    let sc = Scenario::load(&sa2co_sim::data_dir().join("../scenarios/ieee33.toml")).unwrap();
    let mut guard = Guard::new(&sc, PeriodName::Test, Assessor::Exact, Mode::Verified).unwrap();
    let layout = guard.replica().env().layout();
    let mut opt = LocalSolver::new(&sc).unwrap();
    for bad in [f64::NAN, f64::INFINITY] {
        let sac = Sac::new(layout.len(), sc.ess.len(), SacConfig { hidden: 8, ..SacConfig::default() }).unwrap();
        let dir = tempfile::tempdir().unwrap();
        sac.save_policy(dir.path()).unwrap();
        // Corrupt the saved weights, as a diverged training run would leave them.
        let file = dir.path().join("actor.safetensors");
        let mut weights = tch::Tensor::read_safetensors(&file).unwrap();
        for (_, t) in &mut weights {
            let _ = t.fill_(bad);
        }
        tch::Tensor::write_safetensors(&weights, &file).unwrap();
        let spec: Spec = dir.path().to_str().unwrap().parse().unwrap();
        let mut policy = spec.build().unwrap();
        let mut obs = Vec::new();
        guard.replica().env().observe(&mut obs);
        let mut p = vec![0.0; sc.ess.len()];
        policy.act(&Observation { step: 0, obs: &obs, layout }, &mut p);
        assert!(p.iter().any(|x| !x.is_finite()), "{bad}: the broken actor should propose non-finite powers, got {p:?}");
        assert_eq!(guard.replica().admissible(&p), Err(Reason::NotFinite));
        let t = guard.step(Some(&p), &mut opt).unwrap();
        assert_ne!(t.decision.source, Source::Agent);
        assert!(t.decision.p_ess_mw.iter().all(|x| x.is_finite()));
        assert_eq!(t.outcome.violations, 0, "the fallback command is safe by the exact power flow");
    }
}
