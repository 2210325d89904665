//! `sa2co guard-eval`: the frozen security network scored against the exact AC power flow.

use anyhow::{Context, Result};
use sa2co_agent::policy::{Observation, Spec};
use sa2co_guard::net_vs_exact::judge;
use sa2co_guard::security_net::SecurityNet;
use sa2co_guard::{Assessor, Guard, LocalSolver, Mode};
use sa2co_sim::{Env, PeriodName, Scenario};
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct GuardEvalArgs {
    #[arg(long)]
    scenario: PathBuf,
    /// Folder of the frozen network (`security.json`, `security.safetensors`).
    #[arg(long)]
    model: PathBuf,
    #[arg(long, default_value = "test")]
    period: PeriodName,
    /// Also judge this agent's proposal each hour (a policy name or a trained policy folder).
    #[arg(long)]
    agent: Option<Spec>,
    /// Uniform random proposals judged per hour, beside the two extremes.
    #[arg(long, default_value_t = 4)]
    random: usize,
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// With --agent: move the grid on as a guard in this mode decides for the agent's proposals
    /// (`paper`: this network alone, so the agent's false negatives are what that run executes
    /// unsafe) instead of with the proposal when it is safe, else zero power.
    #[arg(long, requires = "agent")]
    follow: Option<Mode>,
    /// Write the report as JSON to FILE (atomically); `-`: on stdout, in place of the text.
    #[arg(long, value_name = "FILE")]
    json: Option<sa2co_store::JsonOut>,
}

pub fn guard_eval(a: GuardEvalArgs) -> Result<()> {
    let sc = Scenario::load(&a.scenario).with_context(|| format!("loading scenario {}", a.scenario.display()))?;
    let mut net = SecurityNet::load(&a.model)?;
    let mut policy = a.agent.as_ref().map(Spec::build).transpose()?;
    let mut obs = Vec::new();
    let mut propose = |env: &Env, out: &mut [f64]| {
        env.observe(&mut obs);
        if let Some(p) = policy.as_mut() {
            p.act(&Observation { step: env.hour() as u64, obs: &obs, layout: env.layout() }, out);
        }
    };
    let agent: Option<&mut dyn FnMut(&Env, &mut [f64])> = if a.agent.is_some() { Some(&mut propose) } else { None };
    let mut opt = LocalSolver::new(&sc).map_err(|e| anyhow::anyhow!("setting up the optimiser: {e}"))?;
    let mut guard = a.follow.map(|m| Assessor::load(Some(&a.model), &sc).and_then(|n| Ok(Guard::new(&sc, a.period, n, m)?))).transpose()?;
    let follow = guard.as_mut().map(|g| (g, &mut opt as &mut dyn sa2co_guard::Optimiser));
    let r = judge(&sc, a.period, &mut net, agent, a.random, a.seed, follow)?;
    if sa2co_store::JsonOut::emit(a.json.as_ref(), &r)? {
        return Ok(());
    }
    println!("security network {} on {} ({:?} period), judged against the exact AC power flow", a.model.display(), sc.name, a.period);
    println!("  proposals          {}  ({} unsafe by the power flow)", r.proposals, r.unsafe_exact);
    println!("  false negatives    {}  ({:.3} % of unsafe)", r.false_negatives, 100.0 * r.fn_rate);
    println!("  false positives    {}  ({:.3} % of safe)", r.false_positives, 100.0 * r.fp_rate);
    if a.agent.is_some() {
        println!("  the agent's own    {} unsafe by the power flow, {} of them passed by the network", r.agent_unsafe_exact, r.agent_false_negatives);
    }
    println!("  voltage RMSE       {:.2e} p.u.  (max |error| {:.2e}, margin {:.2e})", r.rmse_pu, r.max_abs_error_pu, r.margin_pu);
    Ok(())
}
