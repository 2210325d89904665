//! The command line of every process of a run, in one place: the launcher, its supervisor's
//! restart recipes and `sa2co train --cosim` write them with `to_args`, each binary parses them
//! with clap (`#[command(flatten)]`), so the two sides cannot drift apart.
//!
//! Types that belong to other crates (the period, the policy) travel as their text; the binary
//! that owns the type parses it and names what is wrong.

use crate::{RunId, StressArgs};
use sa2co_core::guard::GuardFlags;
use sa2co_core::PeriodName;
use std::path::PathBuf;

/// This process's arguments as `T`, for the binary `name`; prints the usage and exits on bad
/// ones (clap's way). The binaries take no clap dependency of their own for it.
pub fn from_env<T: clap::Args + clap::FromArgMatches>(name: &'static str, about: &'static str) -> T {
    let m = T::augment_args(clap::Command::new(name).about(about)).get_matches();
    T::from_arg_matches(&m).unwrap_or_else(|e| e.exit())
}

/// Builds a command line flag by flag.
#[derive(Default)]
struct Argv(Vec<String>);

impl Argv {
    fn val(mut self, flag: &str, v: impl ToString) -> Self {
        self.0.extend([flag.to_string(), v.to_string()]);
        self
    }
    fn path(self, flag: &str, p: &std::path::Path) -> Self {
        self.val(flag, p.display())
    }
    fn opt<T: ToString>(self, flag: &str, v: Option<T>) -> Self {
        match v {
            Some(v) => self.val(flag, v),
            None => self,
        }
    }
    fn extend(mut self, args: Vec<String>) -> Self {
        self.0.extend(args);
        self
    }
    fn flag(mut self, flag: &str, on: bool) -> Self {
        if on {
            self.0.push(flag.to_string());
        }
        self
    }
}

/// What every agent binary is given (`sa2co run --agent BINARY`, `sa2co swap`).
#[derive(clap::Args, Debug, Clone, Copy, PartialEq, Eq)]
pub struct AgentArgs {
    /// Run id (16 hex digits).
    #[arg(long)]
    pub run: RunId,
    /// 0 for the run's first agent, +1 per swap.
    #[arg(long, default_value_t = 0)]
    pub generation: u32,
    /// Poll instead of blocking on events.
    #[arg(long)]
    pub spin: bool,
}

impl AgentArgs {
    /// This process's arguments; prints the usage and exits on bad ones.
    pub fn from_env() -> Self {
        from_env("agent", "An sa2co agent: proposes ESS powers for each grid state of a co-simulated run")
    }

    pub fn to_args(&self) -> Vec<String> {
        Argv::default().val("--run", self.run).val("--generation", self.generation).flag("--spin", self.spin).0
    }
}

/// `sa2co-agent`: an agent's arguments, and what it runs.
#[derive(clap::Args, Debug, Clone, PartialEq)]
pub struct PolicyAgentArgs {
    #[command(flatten)]
    pub agent: AgentArgs,
    /// `idle`, `rule[:MARGIN_GBP_PER_MWH]`, `random[:SEED]` or a trained policy folder.
    #[arg(long, default_value = "rule")]
    pub policy: String,
    /// Training (`sa2co train --cosim`): learn with SAC in the run folder DIR (its config.json)
    /// instead of acting with --policy.
    #[arg(long, value_name = "DIR")]
    pub learn: Option<PathBuf>,
    /// Training: episodes already done (a resumed run).
    #[arg(long, default_value_t = 0)]
    pub first_episode: u64,
    /// Training: the checkpoint folder to resume the learner from.
    #[arg(long, value_name = "CKDIR", requires = "learn")]
    pub resume_from: Option<PathBuf>,
}

impl PolicyAgentArgs {
    pub fn to_args(&self) -> Vec<String> {
        let mut v = self.agent.to_args();
        v.extend(
            Argv::default()
                .val("--policy", &self.policy)
                .opt("--learn", self.learn.as_ref().map(|p| p.display()))
                .val("--first-episode", self.first_episode)
                .opt("--resume-from", self.resume_from.as_ref().map(|p| p.display()))
                .0,
        );
        v
    }
}

/// `sa2co-sim`.
#[derive(clap::Args, Debug, Clone, PartialEq)]
pub struct SimArgs {
    #[arg(long)]
    pub run: RunId,
    /// Scenario file (TOML).
    #[arg(long)]
    pub scenario: PathBuf,
    #[command(flatten)]
    pub stress: StressArgs,
    #[arg(long, default_value = "test")]
    pub period: PeriodName,
    /// 0 = the whole period.
    #[arg(long, default_value_t = 0)]
    pub steps: usize,
    /// One step every P ms; 0 = lockstep.
    #[arg(long, default_value_t = 0)]
    pub realtime_ms: u64,
    /// How long to wait for the guard's command before giving up on the run.
    #[arg(long, default_value_t = 10_000)]
    pub command_timeout_ms: u64,
    /// Loop over the period, SoE carried on, for runs longer than it (the soak test).
    #[arg(long)]
    pub repeat: bool,
    #[arg(long)]
    pub spin: bool,
    /// Times the period runs (training); episodes are numbered from `first_episode` + 1.
    #[arg(long, default_value_t = 1)]
    pub episodes: u64,
    #[arg(long, default_value_t = 0)]
    pub first_episode: u64,
    /// Wait for the launcher's go-ahead after every K-th episode (training); 0 = never.
    #[arg(long, default_value_t = 0)]
    pub pause_every: u64,
}

impl SimArgs {
    pub fn new(run: RunId, scenario: PathBuf) -> Self {
        SimArgs {
            run,
            scenario,
            stress: StressArgs::default(),
            period: PeriodName::Test,
            steps: 0,
            realtime_ms: 0,
            command_timeout_ms: 10_000,
            repeat: false,
            spin: false,
            episodes: 1,
            first_episode: 0,
            pause_every: 0,
        }
    }

    pub fn to_args(&self) -> Vec<String> {
        Argv::default()
            .val("--run", self.run)
            .path("--scenario", &self.scenario)
            .val("--period", self.period)
            .val("--steps", self.steps)
            .val("--realtime-ms", self.realtime_ms)
            .val("--command-timeout-ms", self.command_timeout_ms)
            .flag("--repeat", self.repeat)
            .flag("--spin", self.spin)
            .val("--episodes", self.episodes)
            .val("--first-episode", self.first_episode)
            .val("--pause-every", self.pause_every)
            .extend(self.stress.to_args())
            .0
    }
}

/// `sa2co-solver`.
#[derive(clap::Args, Debug, Clone, PartialEq)]
pub struct SolverArgs {
    #[arg(long)]
    pub run: RunId,
    #[arg(long)]
    pub scenario: PathBuf,
    #[command(flatten)]
    pub stress: StressArgs,
    #[arg(long)]
    pub spin: bool,
}

impl SolverArgs {
    pub fn to_args(&self) -> Vec<String> {
        Argv::default().val("--run", self.run).path("--scenario", &self.scenario).extend(self.stress.to_args()).flag("--spin", self.spin).0
    }
}

/// `sa2co-guard`.
#[derive(clap::Args, Debug, Clone, PartialEq)]
pub struct GuardArgs {
    #[arg(long)]
    pub run: RunId,
    #[arg(long)]
    pub scenario: PathBuf,
    #[command(flatten)]
    pub stress: StressArgs,
    #[arg(long, default_value = "test")]
    pub period: PeriodName,
    /// From each state's send time; no proposal by then → the solver.
    #[arg(long, default_value_t = sa2co_core::AGENT_DEADLINE_US)]
    pub agent_deadline_us: u64,
    /// From each state's send time; no solver answer by then → hold.
    #[arg(long, default_value_t = sa2co_core::SOLVER_DEADLINE_US)]
    pub solver_deadline_us: u64,
    /// The guard's configuration: assessor, mode and fallback objective, as every command spells it.
    #[command(flatten)]
    pub guard: GuardFlags,
    #[arg(long)]
    pub spin: bool,
    /// Training (`sa2co train --cosim`): the run folder, whose config.json says the algorithm,
    /// seed and security-network settings. SA2CO's proposals are judged by the exact power flow
    /// while the network learns from it, then by the network once it freezes into DIR/security.
    #[arg(long, value_name = "DIR")]
    pub learn: Option<PathBuf>,
    /// Training: episodes already done (a resumed run).
    #[arg(long, default_value_t = 0)]
    pub first_episode: u64,
    /// Training: the checkpoint folder to resume the assessor from.
    #[arg(long, value_name = "CKDIR", requires = "learn")]
    pub resume_from: Option<PathBuf>,
    /// Take over a run in progress from the first state received (the supervisor restarts a
    /// guard that died this way).
    #[arg(long)]
    pub resume: bool,
    /// The simulator loops over the period (`sa2co-sim --repeat`).
    #[arg(long)]
    pub repeat: bool,
}

impl GuardArgs {
    pub fn new(run: RunId, scenario: PathBuf) -> Self {
        GuardArgs {
            run,
            scenario,
            stress: StressArgs::default(),
            period: PeriodName::Test,
            agent_deadline_us: sa2co_core::AGENT_DEADLINE_US,
            solver_deadline_us: sa2co_core::SOLVER_DEADLINE_US,
            guard: GuardFlags::default(),
            spin: false,
            learn: None,
            first_episode: 0,
            resume_from: None,
            resume: false,
            repeat: false,
        }
    }

    pub fn to_args(&self) -> Vec<String> {
        let p = |x: &Option<PathBuf>| x.as_ref().map(|p| p.display().to_string());
        Argv::default()
            .val("--run", self.run)
            .path("--scenario", &self.scenario)
            .val("--period", self.period)
            .val("--agent-deadline-us", self.agent_deadline_us)
            .val("--solver-deadline-us", self.solver_deadline_us)
            .extend(self.guard.to_args())
            .flag("--spin", self.spin)
            .opt("--learn", p(&self.learn))
            .val("--first-episode", self.first_episode)
            .opt("--resume-from", p(&self.resume_from))
            .flag("--resume", self.resume)
            .flag("--repeat", self.repeat)
            .extend(self.stress.to_args())
            .0
    }
}

/// `sa2co-tunnel`: one host's end of a run's tunnel (several hosts, `sa2co_link`).
#[derive(clap::Args, Debug, Clone, PartialEq)]
pub struct TunnelArgs {
    #[arg(long)]
    pub run: RunId,
    /// A leaf under `sa2co/<run>/` to carry (repeatable); nothing else crosses.
    #[arg(long = "allow", required = true)]
    pub allow: Vec<String>,
    /// Zenoh endpoint to listen on, e.g. tcp/10.77.0.2:7447 (repeatable).
    #[arg(long)]
    pub listen: Vec<String>,
    /// Zenoh endpoint to connect to (repeatable).
    #[arg(long)]
    pub connect: Vec<String>,
    /// `user:password` file: the dictionary peers are checked against and this side's credentials.
    #[arg(long)]
    pub password_file: Option<PathBuf>,
    /// Start without --password-file (only to test that such a peer is refused).
    #[arg(long)]
    pub insecure: bool,
    /// Write the tunnel's statistics (JSON) here.
    #[arg(long)]
    pub stats: Option<PathBuf>,
    /// iceoryx2 prefix of the local domain (another domain on the same machine, for tests).
    #[arg(long)]
    pub iox_prefix: Option<String>,
    /// Discovery interval, ms (the data path does not wait for it).
    #[arg(long, default_value_t = 10)]
    pub discover_ms: u64,
    /// Hold every frame sent to the peer this long (µs) before sending it: a WAN stand-in
    /// where the kernel has no netem (0: at once).
    #[arg(long, default_value_t = 0)]
    pub delay_us: u64,
    /// With --delay-us: uniform jitter of ± this many µs.
    #[arg(long, default_value_t = 0)]
    pub jitter_us: u64,
}

impl TunnelArgs {
    pub fn new(run: RunId, allow: Vec<String>) -> Self {
        TunnelArgs { run, allow, listen: vec![], connect: vec![], password_file: None, insecure: false, stats: None, iox_prefix: None, discover_ms: 10, delay_us: 0, jitter_us: 0 }
    }

    pub fn to_args(&self) -> Vec<String> {
        let mut v = Argv::default().val("--run", self.run);
        for a in &self.allow {
            v = v.val("--allow", a);
        }
        for e in &self.listen {
            v = v.val("--listen", e);
        }
        for e in &self.connect {
            v = v.val("--connect", e);
        }
        v.opt("--password-file", self.password_file.as_ref().map(|p| p.display()))
            .flag("--insecure", self.insecure)
            .opt("--stats", self.stats.as_ref().map(|p| p.display()))
            .opt("--iox-prefix", self.iox_prefix.as_ref())
            .val("--discover-ms", self.discover_ms)
            .val("--delay-us", self.delay_us)
            .val("--jitter-us", self.jitter_us)
            .0
    }
}

/// `sa2co remote-exec`: the launcher's local stand-in for a process on another host's `sa2co node`.
#[derive(clap::Args, Debug, Clone, PartialEq)]
pub struct RemoteExecArgs {
    /// The node's Zenoh endpoint, e.g. tcp/192.0.2.7:7447.
    #[arg(long)]
    pub connect: Vec<String>,
    /// The `user:password` file the node was started with (the same on both hosts).
    #[arg(long)]
    pub password_file: PathBuf,
    /// The program and its arguments, as on the node's host.
    #[arg(last = true, required = true)]
    pub argv: Vec<String>,
}

impl RemoteExecArgs {
    /// `--connect … --password-file … --`: what goes before the program.
    pub fn prefix(connect: &[String], password_file: &std::path::Path) -> Vec<String> {
        let mut v = Argv::default();
        for e in connect {
            v = v.val("--connect", e);
        }
        let mut v = v.path("--password-file", password_file).0;
        v.push("--".into());
        v
    }
}

/// `sa2co node`: serves launchers of other hosts.
#[derive(clap::Args, Debug, Clone, PartialEq)]
pub struct NodeArgs {
    /// Zenoh endpoint to listen on, e.g. tcp/0.0.0.0:7447; the run's tunnel listens on the next port.
    #[arg(long, required = true)]
    pub listen: Vec<String>,
    /// `user:password` file (the same on both hosts; mode 0600).
    #[arg(long)]
    pub password_file: PathBuf,
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::{Args, Command, FromArgMatches};

    /// Parses `argv` as clap does in the binary that flattens `T`.
    fn parse<T: Args + FromArgMatches>(argv: &[String]) -> Result<T, clap::Error> {
        let m = T::augment_args(Command::new("p").no_binary_name(true)).try_get_matches_from(argv)?;
        T::from_arg_matches(&m)
    }

    /// Every field set away from its default travels through `to_args` and back: a flag that
    /// one side spells and the other does not would fail here.
    #[test]
    fn what_the_launcher_writes_each_process_parses() {
        let run = RunId(0x0123_4567_89ab_cdef);
        let agent = AgentArgs { run, generation: 3, spin: true };
        assert_eq!(parse::<AgentArgs>(&agent.to_args()).unwrap(), agent);
        let policy = PolicyAgentArgs { agent, policy: "random:7".into(), learn: Some("/r/out".into()), first_episode: 4, resume_from: Some("/r/out/checkpoint".into()) };
        assert_eq!(parse::<PolicyAgentArgs>(&policy.to_args()).unwrap(), policy);
        let sim = SimArgs {
            period: PeriodName::Train,
            steps: 48,
            realtime_ms: 5,
            command_timeout_ms: 7,
            repeat: true,
            spin: true,
            episodes: 3,
            first_episode: 2,
            pause_every: 1,
            stress: StressArgs { load_scale: 1.3, renewable_scale: 0.1 + 0.2 },
            ..SimArgs::new(run, "/s/ieee33.toml".into())
        };
        assert_eq!(parse::<SimArgs>(&sim.to_args()).unwrap(), sim);
        let solver = SolverArgs { run, scenario: "/s/a b.toml".into(), stress: StressArgs { load_scale: 1.5, renewable_scale: 1.0 }, spin: true };
        assert_eq!(parse::<SolverArgs>(&solver.to_args()).unwrap(), solver);
        let guard = GuardArgs {
            period: PeriodName::Train,
            agent_deadline_us: 11,
            solver_deadline_us: 22,
            guard: GuardFlags {
                assessor: "/m/security".into(),
                exact_band: Some(0.01),
                guard_mode: sa2co_core::Mode::Paper,
                fallback: sa2co_core::Fallback::Project,
                reserve: sa2co_core::Reserve::Off,
            },
            spin: true,
            resume: true,
            repeat: true,
            stress: StressArgs { load_scale: 1.0, renewable_scale: 0.0 },
            ..GuardArgs::new(run, "/s/ieee33.toml".into())
        };
        assert_eq!(parse::<GuardArgs>(&guard.to_args()).unwrap(), guard);
        let learning = GuardArgs { guard: GuardFlags::default(), learn: Some("/r/out".into()), first_episode: 5, resume_from: Some("/r/ck".into()), ..guard };
        assert_eq!(parse::<GuardArgs>(&learning.to_args()).unwrap(), learning);
        let tunnel = TunnelArgs {
            listen: vec!["tcp/10.77.0.2:7447".into()],
            connect: vec!["tcp/10.77.0.1:7447".into(), "tcp/[::1]:7448".into()],
            password_file: Some("/r/pw".into()),
            insecure: true,
            stats: Some("/r/a b.json".into()),
            iox_prefix: Some("rogue_".into()),
            discover_ms: 3,
            delay_us: 10_000,
            jitter_us: 2_000,
            ..TunnelArgs::new(run, vec!["state".into(), "wake/agent".into()])
        };
        assert_eq!(parse::<TunnelArgs>(&tunnel.to_args()).unwrap(), tunnel);
        let mut argv = RemoteExecArgs::prefix(&["tcp/192.0.2.7:7447".into()], std::path::Path::new("/r/pw"));
        argv.extend(["/bin/sa2co-agent".to_string(), "--run".into(), "x".into()]);
        let re = parse::<RemoteExecArgs>(&argv).unwrap();
        assert_eq!((re.connect, re.argv), (vec!["tcp/192.0.2.7:7447".to_string()], vec!["/bin/sa2co-agent".to_string(), "--run".into(), "x".into()]));
    }

    /// The defaults a binary fills in are those of `new`.
    #[test]
    fn defaults_agree() {
        let run = RunId(1);
        let minimal = |s: &str| -> Vec<String> { ["--run", "0000000000000001", "--scenario", s].map(String::from).to_vec() };
        assert_eq!(parse::<SimArgs>(&minimal("x.toml")).unwrap(), SimArgs::new(run, "x.toml".into()));
        assert_eq!(parse::<GuardArgs>(&minimal("x.toml")).unwrap(), GuardArgs::new(run, "x.toml".into()));
        let e = parse::<GuardArgs>(&[minimal("x.toml"), vec!["--fallback".into(), "nearest".into()]].concat()).unwrap_err().to_string();
        assert!(e.contains("'nearest'") && e.contains("[possible values: cost, project]"), "{e}");
    }
}
