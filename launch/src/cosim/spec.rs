//! What runs as the agent and what judges it: `--agent` and `--guard`, and the model shipped
//! for a scenario when neither is given.

use super::procs::{sibling, spawn, Proc};
use anyhow::Result;
use sa2co_agent::policy::{Spec, INT8_PREFIX};
use sa2co_ipc::args::{AgentArgs, PolicyAgentArgs};
use sa2co_ipc::{Role, RunId};
use sa2co_store::{shipped_model, RunFolder, SecurityFolder};
use std::os::unix::fs::PermissionsExt;
use std::path::{Path, PathBuf};
use std::str::FromStr;

/// What runs as the agent: one of sa2co-agent's policies, an outside binary, which is given
/// `--run HEX --generation N [--spin]`, or a Python file (`python:FILE.py`), run as
/// `python3 -m sa2co.agent FILE.py --run HEX --generation N [--spin]` (the `sa2co` Python
/// package, `python/`; `SA2CO_PYTHON` names another interpreter).
#[derive(Debug, Clone, PartialEq)]
pub enum AgentSpec {
    Policy(Spec, String),
    Binary(PathBuf),
    Python(PathBuf),
}

/// How `--agent` names a Python agent.
pub const PYTHON_PREFIX: &str = "python:";

impl FromStr for AgentSpec {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        if let Some(file) = s.strip_prefix(PYTHON_PREFIX) {
            let p = Path::new(file);
            if !p.is_file() {
                return Err(format!("'{s}': no such Python file (python:FILE.py, a file that defines act(observation) -> powers, or a class with that method)"));
            }
            // Absolute, so that `sa2co swap` run from another folder names the same file.
            return p.canonicalize().map(AgentSpec::Python).map_err(|e| format!("'{s}': {e}"));
        }
        // A policy folder may come as `int8:FOLDER`; the prefix stays on the name sa2co-agent gets.
        let (prefix, rest) = s.strip_prefix(INT8_PREFIX).map_or(("", s), |r| (INT8_PREFIX, r));
        let p = Path::new(rest);
        if prefix.is_empty() && p.is_file() {
            let exec = p.metadata().map(|m| m.permissions().mode() & 0o111 != 0).unwrap_or(false);
            if !exec {
                return Err(format!("'{s}' is a file but not executable (an agent is a policy name, a trained policy folder or an agent binary)"));
            }
            return p.canonicalize().map(AgentSpec::Binary).map_err(|e| format!("'{s}': {e}"));
        }
        if p.is_dir() {
            // Absolute, so that `sa2co swap` run from another folder names the same checkpoint.
            let abs = format!("{prefix}{}", std::path::absolute(p).map_err(|e| format!("'{s}': {e}"))?.display());
            return abs.parse::<Spec>().map(|spec| AgentSpec::Policy(spec, abs));
        }
        s.parse::<Spec>().map(|spec| AgentSpec::Policy(spec, s.to_string()))
    }
}

impl AgentSpec {
    /// A bare `mpc` controls the run's own scenario.
    pub fn for_scenario(self, scenario: &Path) -> Result<Self, String> {
        match self {
            AgentSpec::Policy(Spec::Mpc { scenario: None }, _) => format!("mpc:{}", scenario.display()).parse(),
            other => Ok(other),
        }
    }

    pub fn name(&self) -> String {
        match self {
            AgentSpec::Policy(_, s) => s.clone(),
            AgentSpec::Binary(p) => p.display().to_string(),
            AgentSpec::Python(p) => format!("{PYTHON_PREFIX}{}", p.display()),
        }
    }

    /// How a user reads it: a policy folder as [`sa2co_store::shown`] shows it.
    pub fn shown(&self) -> String {
        match self {
            AgentSpec::Policy(Spec::Checkpoint(..), s) => {
                s.strip_prefix(INT8_PREFIX).map_or_else(|| sa2co_store::shown(Path::new(s)), |d| format!("{INT8_PREFIX}{}", sa2co_store::shown(Path::new(d))))
            }
            _ => self.name(),
        }
    }

    /// Starts it as agent `generation` of `run`: sa2co-agent with the policy, or the binary
    /// with [`AgentArgs`] alone.
    pub fn spawn(&self, run: RunId, generation: u32, spin: bool, core: Option<usize>) -> Result<Proc> {
        let agent = AgentArgs { run, generation, spin };
        match self {
            AgentSpec::Policy(_, s) => {
                let args = PolicyAgentArgs { agent, policy: s.clone(), learn: None, first_episode: 0, resume_from: None };
                spawn(Role::Agent, generation, &sibling("sa2co-agent")?, &args.to_args(), core)
            }
            AgentSpec::Binary(p) => spawn(Role::Agent, generation, p, &agent.to_args(), core),
            AgentSpec::Python(file) => {
                let python = std::env::var_os("SA2CO_PYTHON").map_or_else(|| PathBuf::from("python3"), PathBuf::from);
                let mut args = vec!["-m".to_string(), "sa2co.agent".to_string(), file.display().to_string()];
                args.extend(agent.to_args());
                spawn(Role::Agent, generation, &python, &args, core)
            }
        }
    }
}

/// The frozen security network that came with a policy (`--guard network`): the `security/`
/// folder beside a trained policy folder (`sa2co train --out DIR` writes `DIR/policy/` and
/// `DIR/security/`), when there is one.
pub fn policy_network(agent: &AgentSpec) -> Option<PathBuf> {
    match agent {
        AgentSpec::Policy(Spec::Checkpoint(dir, _), _) => dir.parent().map(|d| RunFolder::new(d).security()).filter(SecurityFolder::exists).map(|s| s.dir().to_owned()),
        _ => None,
    }
}

/// The policy shipped in `models/` for a scenario file, if there is one.
pub fn shipped_agent(scenario: &Path) -> Result<AgentSpec> {
    let policy = shipped_model(scenario).policy();
    let spec = if policy.exists() { policy.dir().to_string_lossy().into_owned() } else { "rule".to_owned() };
    spec.parse().map_err(anyhow::Error::msg)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_network_of_a_policy_is_the_one_beside_its_folder() {
        let dir = tempfile::tempdir().unwrap();
        let policy = dir.path().join("policy");
        std::fs::create_dir_all(&policy).unwrap();
        std::fs::write(policy.join("sac.json"), "{}").unwrap();
        let agent: AgentSpec = policy.to_str().unwrap().parse().unwrap();
        assert_eq!(agent.name(), policy.display().to_string(), "a folder goes to sa2co-agent as it is, made absolute");
        assert_eq!(policy_network(&agent), None);
        let security = dir.path().join("security");
        std::fs::create_dir_all(&security).unwrap();
        std::fs::write(security.join("security.json"), "{}").unwrap();
        assert_eq!(policy_network(&agent), Some(security.clone()));
        // The same policy in int8: named absolute for sa2co-agent, and the same network beside it.
        let int8: AgentSpec = format!("int8:{}", policy.display()).parse().unwrap();
        assert_eq!(int8, AgentSpec::Policy(Spec::Checkpoint(policy.clone(), sa2co_agent::policy::Precision::Int8), format!("int8:{}", policy.display())));
        assert_eq!(policy_network(&int8), Some(security));
        assert!("int8:/no/such/policy".parse::<AgentSpec>().unwrap_err().contains("trained policy folder"));
        assert_eq!(policy_network(&"rule".parse().unwrap()), None);
    }

    #[test]
    fn a_python_agent_is_named_by_its_absolute_file() {
        let dir = tempfile::tempdir().unwrap();
        let file = dir.path().join("agent.py");
        std::fs::write(&file, "def act(obs):\n    return [0.0]\n").unwrap();
        let spec: AgentSpec = format!("python:{}", file.display()).parse().unwrap();
        let abs = file.canonicalize().unwrap();
        assert_eq!(spec, AgentSpec::Python(abs.clone()));
        assert_eq!(spec.name(), format!("python:{}", abs.display()));
        assert_eq!(spec.name().parse::<AgentSpec>().unwrap(), spec, "what `sa2co swap` sends parses to the same agent");
        assert_eq!(policy_network(&spec), None);
        assert!("python:/no/such.py".parse::<AgentSpec>().unwrap_err().contains("no such Python file"));
    }
}
