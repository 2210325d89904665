//! The learning processes of a co-simulated training run (`sa2co train --cosim`): the agent
//! that learns while it proposes, and the guard whose SA2CO network learns.

use crate::trainer::Learner;
use anyhow::Context;
use sa2co_agent::action_to_power;
use sa2co_agent::process::open;
use sa2co_agent::train::{Progress, TrainConfig};
use sa2co_ipc::agent::Side;
use sa2co_ipc::args::AgentArgs;
use sa2co_ipc::msg::Lifecycle;
use sa2co_ipc::service::Error;
use sa2co_ipc::{LifeKind, Role};
use sa2co_sim::{Env, PeriodName, Scenario};
use sa2co_store::{Checkpoint, RunFolder};
use std::path::Path;

/// A proposal waiting for its transition.
struct Pending {
    step: u64,
    obs: Vec<f64>,
    action: Vec<f64>,
    bounds: Vec<(f64, f64)>,
}

/// What the learning agent keeps between wake-ups.
struct Learning<'a> {
    learner: Learner,
    pending: Option<Pending>,
    learned: u64,
    first_episode: u64,
    hours: u64,
    dir: &'a Path,
    episodes: usize,
}

impl Learning<'_> {
    /// Learns from the pending proposal's transition if it has arrived; reports an episode's end.
    fn learn_arrived(&mut self, side: &Side, run: u64) -> Result<(), Error> {
        while let Some(tr) = side.transition()? {
            let h = tr.header;
            let Some(p) = self.pending.as_ref().filter(|p| h.meta.step == p.step) else { continue };
            if tr.obs.len() != p.obs.len() || tr.action.len() != p.action.len() {
                return Err(Error(format!(
                    "transition of step {}: {} observations and {} ESS, the state had {} and {}",
                    h.meta.step,
                    tr.obs.len(),
                    tr.action.len(),
                    p.obs.len(),
                    p.action.len()
                )));
            }
            let stored = Learner::stored_action(&p.action, &tr.action, &p.bounds);
            self.learner.learn(&p.obs, &stored, h.reward, 0.0, &tr.next_obs, h.done == 1);
            self.learned += 1;
            if h.done == 1 {
                let mut m = Lifecycle::new(run, h.meta.step, LifeKind::Episode, Role::Agent, (self.first_episode + (h.meta.step + 1) / self.hours) as u32);
                m.value = [self.learner.last.alpha, self.learner.last.critic_loss];
                side.tell(m)?;
            }
            self.pending = None;
        }
        Ok(())
    }

    /// Answers the launcher's checkpoint requests with the learner's part (and the policy after the last episode).
    fn serve_checkpoints(&mut self, side: &Side, run: u64) -> Result<(), Error> {
        while let Some(m) = side.lifecycle()? {
            if m.kind() != Ok(LifeKind::Checkpoint) {
                continue;
            }
            if self.pending.is_some() {
                return Err(Error(format!("checkpoint after step {} requested before its transition arrived", m.meta.step)));
            }
            let save = || -> anyhow::Result<()> {
                let run = RunFolder::new(self.dir);
                self.learner.save(&run.checkpoint_tmp())?;
                if m.generation as usize == self.episodes {
                    self.learner.sac.save_policy(run.policy().dir())?;
                }
                Ok(())
            };
            save().map_err(|e| Error(format!("writing the agent's checkpoint: {e:#}")))?;
            side.tell(Lifecycle::new(run, m.meta.step, LifeKind::Checkpointed, Role::Agent, m.generation))?;
        }
        Ok(())
    }
}

/// Training (`sa2co train --cosim`): proposes with a [`Learner`] for each state, learns from each
/// step's transition before proposing the next (as in-process training does), reports every
/// episode's end, and answers the launcher's checkpoint requests with the learner's part (and
/// the policy after the last episode). Returns the number of transitions learned.
pub fn serve_learning(a: AgentArgs, dir: &Path, first_episode: u64, resume_from: Option<&Path>) -> anyhow::Result<u64> {
    let cfg = TrainConfig::load(dir)?;
    let sc = Scenario::load(&cfg.scenario).with_context(|| format!("loading scenario {}", cfg.scenario.display()))?;
    let env = Env::new(&sc, PeriodName::Train)?;
    let (layout, hours) = (env.layout(), env.hours() as u64);
    anyhow::ensure!(!cfg.algo.unguarded(), "{}: {:?} executes its own proposals; the co-simulation trains the guarded algorithms", dir.display(), cfg.algo);
    let mut learner = Learner::new(layout.len(), layout.n_ess, cfg.sac, cfg.seed, cfg.episodes as u64 * hours, None, cfg.fine_tune.as_ref())?;
    if let Some(ck) = resume_from {
        learner.restore(&Checkpoint::new(ck), &Progress { episodes_done: first_episode as usize, env_steps: first_episode * hours, lambda: None })?;
    }
    let mut session = open(a).learning().open()?;
    let run = a.run.0;
    let mut l = Learning { learner, pending: None, learned: 0, first_episode, hours, dir, episodes: cfg.episodes };
    let mut out = vec![0.0; layout.n_ess];
    while let Some(s) = session.next_state_while(|side| {
        l.learn_arrived(side, run)?;
        l.serve_checkpoints(side, run)
    })? {
        // The simulator sends a step's transition before the next state: it is here by now.
        l.learn_arrived(session.side(), run)?;
        if let Some(p) = &l.pending {
            return Err(Error(format!("the state of step {} came, the transition of step {} did not", s.step, p.step)).into());
        }
        anyhow::ensure!(s.layout == layout, "state of step {}: layout {:?}, the training scenario's is {layout:?}", s.step, s.layout);
        if s.step % hours == 0 {
            l.learner.begin_episode(first_episode + s.step / hours);
        }
        let bounds: Vec<(f64, f64)> = s.bounds().collect();
        let action = l.learner.propose(s.observation());
        for (k, p) in out.iter_mut().enumerate() {
            *p = action_to_power(action[k], bounds[k].0, bounds[k].1);
        }
        session.propose(&s, &out)?;
        l.pending = Some(Pending { step: s.step, obs: s.observation().to_vec(), action, bounds });
    }
    Ok(l.learned)
}

/// The `sa2co-agent-learn` process of `sa2co train --cosim`: learns (SAC with prioritised
/// replay, libtorch) from the run's transitions while it proposes.
pub fn main() -> anyhow::Result<()> {
    let a: sa2co_ipc::args::PolicyAgentArgs = sa2co_ipc::args::from_env("sa2co-agent-learn", "Learns while proposing ESS powers in a co-simulated training run");
    let Some(dir) = &a.learn else { anyhow::bail!("sa2co-agent-learn needs --learn DIR (the training run's folder); a trained policy is served by sa2co-agent") };
    // One thread: as fast as two for these sizes, and the other core serves the other processes.
    tch::set_num_threads(1);
    serve_learning(a.agent, dir, a.first_episode, a.resume_from.as_deref())?;
    Ok(())
}

/// The `sa2co-guard-learn` process: `sa2co-guard` with SA2CO's learning assessor, for a run
/// that trains its security network.
pub fn main_guard() -> anyhow::Result<()> {
    sa2co_guard::process::main("sa2co-guard-learn", Some(crate::learning::make))
}
