//! `sa2co-guard`: the guard process of a co-simulated run (started by `sa2co run`).

use anyhow::Context;
use sa2co_guard::assess::restore_assessor;
use sa2co_guard::learning::Learning;
use sa2co_guard::process::{serve, GuardArgs, Training};
use sa2co_guard::security::SecurityConfig;
use sa2co_guard::{Assessor, Mode};
use sa2co_ipc::args::GuardArgs as Args;
use sa2co_sim::{PeriodName, Scenario};
use sa2co_store::{Checkpoint, RunFolder};
use std::time::Duration;

/// The parts of a run's config.json the guard needs (it is written by `sa2co train`).
#[derive(serde::Deserialize)]
struct TrainPart {
    algo: String,
    seed: u64,
    security: SecurityConfig,
}

fn main() -> anyhow::Result<()> {
    let a: Args = sa2co_ipc::args::from_env("sa2co-guard", "Assesses every proposal of a co-simulated run, with the exact AC power flow or a frozen security network");
    let period: PeriodName = a.period.parse().map_err(|e| anyhow::anyhow!("--period: {e}"))?;
    anyhow::ensure!(a.agent_deadline_us < a.solver_deadline_us, "--agent-deadline-us ({}) must be below --solver-deadline-us ({})", a.agent_deadline_us, a.solver_deadline_us);
    let sc = Scenario::load_with(&a.scenario, &a.stress).with_context(|| format!("loading scenario {}", a.scenario.display()))?;
    // The process's own configuration, exactly as the flags say; a training run's is its algorithm's.
    let mut config = a.guard.config(None).map_err(anyhow::Error::msg)?;
    anyhow::ensure!(
        a.learn.is_none() || a.guard == sa2co_core::guard::GuardFlags::default(),
        "--learn: a training run's guard is its algorithm's (config.json); --guard, --exact-band, --guard-mode and --fallback go with a run"
    );
    let mut assessor = Assessor::from_config(&config.assessor, &sc).context("--guard")?;
    let training = match &a.learn {
        None => None,
        Some(dir) => {
            let run = RunFolder::new(dir);
            let path = run.config();
            let cfg: TrainPart = serde_json::from_str(&std::fs::read_to_string(&path).with_context(|| format!("reading {}", path.display()))?)
                .with_context(|| format!("parsing {}", path.display()))?;
            // Training judges as the paper does: the assessor alone (SA2CO's learning network, or exact).
            config.mode = Mode::Paper;
            if cfg.algo == "sa2co" {
                assessor = Assessor::Learning(Box::new(Learning::new(&sc, cfg.security, run.security().dir(), cfg.seed)?));
            }
            if let Some(ck) = &a.resume_from {
                restore_assessor(&mut assessor, &sc, &run, &Checkpoint::new(ck))?;
            }
            let hours = sa2co_sim::Env::new(&sc, period)?.hours() as u64;
            Some(Training { dir: dir.clone(), hours, first_episode: a.first_episode })
        }
    };
    let args = GuardArgs {
        run: a.run,
        period,
        agent_deadline: Duration::from_micros(a.agent_deadline_us),
        solver_deadline: Duration::from_micros(a.solver_deadline_us),
        spin: a.spin,
        resume: a.resume,
        repeat: a.repeat,
        config,
    };
    serve(args, &sc, assessor, training)?;
    Ok(())
}
