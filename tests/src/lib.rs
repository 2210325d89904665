//! Helpers for the end-to-end tests: the built binaries, runs of `sa2co`, their per-step traces,
//! and the same policy run in one process through the libraries.
//!
//! How the binaries are found: `env!("CARGO_BIN_EXE_…")` exists only for a package's own
//! binaries, and these belong to five other packages. `scripts/test.sh` builds them before the
//! tests, with the tests' feature set, and names their folder in `SA2CO_BIN`. Without it, the
//! first test to need them runs `cargo build --bins` for those packages, once per test binary,
//! with this test's profile (read off the test executable's path, `<target>/<profile>/deps/…`)
//! into its own target directory, `<target>/e2e/`. Its own, because a build with another feature
//! set rebuilds shared library artifacts in place, under the feet of the `cargo test` that is
//! running (its doctests then fail to link). Cargo has released its build lock by the time tests
//! run.

use sa2co_agent::features::ObsNorm;
use sa2co_agent::policy::{Observation, Spec};
use sa2co_agent::train::SacConfig;
use sa2co_guard::in_process;
use sa2co_guard::security_net::SecurityMeta;
use sa2co_guard::{Assessor, Guard, LocalSolver, Mode};
use sa2co_sim::{Env, PeriodName, Scenario};
use sa2co_store::PolicyFolder;
use safetensors::tensor::{Dtype, TensorView};
use serde_json::Value;
use std::collections::HashMap;
use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::mpsc::{channel, Receiver};
use std::sync::OnceLock;
use std::time::Duration;

/// The packages whose binaries make a run.
const PACKAGES: [&str; 5] = ["sa2co-launch", "sa2co-sim", "sa2co-agent", "sa2co-guard", "sa2co-solver"];

fn workspace() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).parent().expect("tests/ sits in the workspace").to_path_buf()
}

/// `SA2CO_BIN`, or `<target>/e2e/<profile>/`, with every process binary built and fresh.
pub fn bin_dir() -> &'static Path {
    static DIR: OnceLock<PathBuf> = OnceLock::new();
    DIR.get_or_init(|| {
        if let Some(dir) = std::env::var_os("SA2CO_BIN").map(PathBuf::from) {
            assert!(dir.join("sa2co").is_file(), "SA2CO_BIN={}: no sa2co binary there", dir.display());
            return dir;
        }
        let exe = std::env::current_exe().expect("the test executable's path");
        let own = exe.parent().and_then(Path::parent).expect("tests run from <target>/<profile>/deps");
        let dir_name = own.file_name().and_then(|n| n.to_str()).unwrap_or_else(|| panic!("cannot tell the profile from {}", own.display()));
        let profile = if dir_name == "debug" { "dev" } else { dir_name };
        let target = own.parent().expect("<target>/<profile>").join("e2e");
        let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
        let mut cmd = Command::new(cargo);
        cmd.current_dir(workspace()).args(["build", "--bins", "--profile", profile, "--target-dir"]).arg(&target);
        for p in PACKAGES {
            cmd.args(["-p", p]);
        }
        let features: Vec<&str> =
            [(cfg!(feature = "train"), "sa2co-launch/train"), (cfg!(feature = "hosts"), "sa2co-launch/hosts")].into_iter().filter(|f| f.0).map(|f| f.1).collect();
        if !features.is_empty() {
            cmd.args(["--features", &features.join(",")]);
        }
        let status = cmd.status().expect("running cargo build");
        assert!(status.success(), "cargo build of the process binaries failed");
        target.join(dir_name)
    })
}

pub fn bin(name: &str) -> PathBuf {
    bin_dir().join(name)
}

pub fn scenario_path() -> PathBuf {
    workspace().join("scenarios/ieee33.toml")
}

/// One row of `--trace`: column name → text.
pub type Row = HashMap<String, String>;

pub fn read_trace(path: &Path) -> Vec<Row> {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("reading {}: {e}", path.display()));
    let mut lines = text.lines();
    let head: Vec<String> = lines.next().expect("a header").split(',').map(String::from).collect();
    lines.map(|l| head.iter().cloned().zip(l.split(',').map(String::from)).collect()).collect()
}

/// Column `name` of a row as a number.
pub fn num(r: &Row, name: &str) -> f64 {
    r.get(name).unwrap_or_else(|| panic!("no column {name}")).parse().unwrap_or_else(|_| panic!("column {name}: {:?} is not a number", r[name]))
}

/// A finished run: its summary and its per-step trace.
pub struct Finished {
    pub summary: Value,
    pub trace: Vec<Row>,
    pub stderr: String,
}

/// A run in progress, with the run id and the process ids it announced.
pub struct Running {
    pub child: Child,
    pub run_id: String,
    pub pids: HashMap<String, u32>,
    dir: tempfile::TempDir,
    stderr: Receiver<String>,
    /// The lines of stderr read so far.
    log: Vec<String>,
}

/// Starts `sa2co run` on the IEEE 33-bus scenario with `args`, writing summary and trace.
pub fn start(args: &[&str]) -> Running {
    start_env(args, &[])
}

/// [`start`] with environment variables for `sa2co run` and the processes it starts.
pub fn start_env(args: &[&str], env: &[(&str, &str)]) -> Running {
    let dir = tempfile::tempdir().expect("a temporary directory");
    let mut child = Command::new(bin("sa2co"))
        .envs(env.iter().copied())
        .arg("run")
        .arg("--scenario")
        .arg(scenario_path())
        .args(args)
        .arg("--json")
        .arg(dir.path().join("summary.json"))
        .arg("--trace")
        .arg(dir.path().join("trace.csv"))
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("starting sa2co run");
    let (tx, rx) = channel();
    let pipe = child.stderr.take().expect("piped stderr");
    std::thread::spawn(move || {
        for line in BufReader::new(pipe).lines().map_while(Result::ok) {
            if tx.send(line).is_err() {
                break;
            }
        }
    });
    let mut r = Running { child, run_id: String::new(), pids: HashMap::new(), dir, stderr: rx, log: Vec::new() };
    // "sa2co run <id>: sim=<pid> solver=<pid> guard=<pid> agent=<pid>"
    let line = r.line_where("sa2co run announces its processes", |l| l.starts_with("sa2co run ") && l.contains(" sim="));
    let (head, pids) = line.split_once(": ").expect("id: pids");
    r.run_id = head.trim_start_matches("sa2co run ").to_string();
    r.pids = pids.split_whitespace().filter_map(|kv| kv.split_once('=')).map(|(k, v)| (k.to_string(), v.parse().expect("a pid"))).collect();
    r
}

impl Running {
    /// Reads stderr up to the first line that satisfies `want` (two minutes at most: the
    /// processes load libtorch on a loaded machine).
    fn line_where(&mut self, what: &str, want: impl Fn(&str) -> bool) -> String {
        loop {
            let l = self.stderr.recv_timeout(Duration::from_secs(120)).unwrap_or_else(|e| panic!("{what}: {e}; stderr so far:\n{}", self.log.join("\n")));
            self.log.push(l.clone());
            if want(&l) {
                return l;
            }
        }
    }

    /// Waits until every process is ready and the simulator has been started; a test that acts
    /// mid-run counts its time from here, not from the launch (start-up takes seconds).
    pub fn wait_started(&mut self) {
        let head = format!("sa2co run {}: ", self.run_id);
        self.line_where("sa2co run says when it has started", |l| l.starts_with(&head) && l.ends_with("started"));
    }

    /// Waits for the run to end: how it ended and all it wrote to stderr.
    fn wait(&mut self) -> (std::process::ExitStatus, String) {
        let status = self.child.wait().expect("waiting for sa2co run");
        let rest: Vec<String> = self.stderr.iter().collect();
        (status, self.log.iter().chain(&rest).cloned().collect::<Vec<_>>().join("\n"))
    }

    /// Waits for the run to end and asserts it failed; returns its stderr.
    pub fn fail(mut self) -> String {
        let (status, stderr) = self.wait();
        assert!(!status.success(), "sa2co run was to fail:\n{stderr}");
        stderr
    }

    /// Waits for the run to end and asserts it succeeded.
    pub fn finish(mut self) -> Finished {
        let (status, stderr) = self.wait();
        assert!(status.success(), "sa2co run failed ({status}):\n{stderr}");
        let summary = std::fs::read_to_string(self.dir.path().join("summary.json")).expect("the summary");
        Finished { summary: serde_json::from_str(&summary).expect("summary JSON"), trace: read_trace(&self.dir.path().join("trace.csv")), stderr }
    }
}

/// A test that fails half-way does not leave its run going (the processes follow the launcher).
impl Drop for Running {
    fn drop(&mut self) {
        if let Ok(None) = self.child.try_wait() {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
    }
}

/// Runs `cmd` (an `sa2co` command that takes `--json FILE`) to the end with the JSON report
/// written to a file of its own, asserts it succeeded, prints what it printed, and returns the report.
pub fn report_of(cmd: &mut Command) -> Value {
    let dir = tempfile::tempdir().unwrap();
    let json = dir.path().join("report.json");
    let out = cmd.arg("--json").arg(&json).output().unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{stdout}{}", String::from_utf8_lossy(&out.stderr));
    println!("{stdout}");
    serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap()
}

/// `sa2co run … ` to the end.
pub fn run(args: &[&str]) -> Finished {
    start(args).finish()
}

/// SIGKILL, as `kill -9`.
pub fn kill9(pid: u32) {
    // SAFETY: sends a signal; the pid is a child of a child we are still waiting for.
    assert_eq!(unsafe { libc::kill(pid as libc::pid_t, libc::SIGKILL) }, 0, "kill -9 {pid}");
}

/// SIGSTOP, a hang: the process stays, does nothing, and keeps its shared memory.
pub fn sigstop(pid: u32) {
    // SAFETY: as in kill9.
    assert_eq!(unsafe { libc::kill(pid as libc::pid_t, libc::SIGSTOP) }, 0, "kill -STOP {pid}");
}

/// From step `from` on, the agent (of `generation`, when given) serves every step, but for one
/// whose proposal came late (two vCPUs shared with the suite's other tests): the guard's fallback
/// serves that one, and says why. At least 90 % are the agent's. Returns the late steps.
pub fn assert_agent_serves(trace: &[Row], from: usize, generation: Option<&str>) -> Vec<usize> {
    let after = &trace[from..];
    let odd: Vec<(usize, &Row)> =
        after.iter().enumerate().filter(|(_, r)| !(r["source"] == "agent" && generation.is_none_or(|g| r["generation"] == g))).map(|(i, r)| (from + i, r)).collect();
    let late: Vec<usize> = odd.iter().filter(|(_, r)| r["source"] != "agent" && r["reason"] == "agent_late").map(|&(i, _)| i).collect();
    let shown: Vec<(usize, &str, &str)> = odd.iter().map(|(i, r)| (*i, r["source"].as_str(), r["reason"].as_str())).collect();
    assert_eq!(late.len(), odd.len(), "from step {from} the agent serves every step, or a late one goes to the fallback: {shown:?}");
    assert!(odd.len() * 10 <= after.len(), "the agent serves at least 90 % of the steps from {from}: {shown:?} of {}", after.len());
    late
}

/// Replays the executed powers of a trace through a fresh environment, as an independent check
/// of what the simulator did: each step's cost and SoE must be the trace's, bit for bit (so
/// every command was within its bounds at the state it was executed in), and every command
/// from the agent must pass the exact power-flow check there (none unassessed got through).
/// A trace longer than the period (`--repeat`) is replayed looping over it.
pub fn assert_replays(trace: &[Row]) {
    replay(trace, true);
}

/// Replays a trace as [`assert_replays`] does (asserting the agent's commands safe when
/// `agent_safe`); returns the hours the replay's exact power flow puts a bus outside the limits.
pub fn replay(trace: &[Row], agent_safe: bool) -> usize {
    let sc = Scenario::load(&scenario_path()).expect("the scenario");
    let mut env = Env::new(&sc, PeriodName::Test).expect("an environment");
    let mut guard = sa2co_guard::Replica::new(&sc, PeriodName::Test).expect("a replica");
    let n = sc.ess.len();
    let mut unsafe_hours = 0;
    for (i, r) in trace.iter().enumerate() {
        // A run with --repeat loops over the period, SoE carried on.
        if env.done() {
            env.rewind();
            guard.rewind();
        }
        let p: Vec<f64> = (1..=n).map(|k| num(r, &format!("p_ess_mw_{k}"))).collect();
        if agent_safe && r["source"] == "agent" {
            assert_eq!(guard.check(&p).reason, sa2co_ipc::Reason::Safe, "step {i}: an agent command the exact power flow refuses");
        }
        let res = env.step(&p).unwrap_or_else(|e| panic!("step {i}: the replay refuses the executed command {p:?}: {e}"));
        unsafe_hours += usize::from(res.violations > 0);
        guard.commit(&p).expect("the replica steps");
        assert_eq!(num(r, "cost_gbp").to_bits(), res.cost_gbp.to_bits(), "step {i}: cost");
        for (k, s) in env.soe().iter().enumerate() {
            assert_eq!(num(r, &format!("soe_{}", k + 1)).to_bits(), s.to_bits(), "step {i}: ESS {} SoE", k + 1);
        }
    }
    unsafe_hours
}

/// One step of the in-process reference.
#[derive(Debug, Clone, PartialEq)]
pub struct Step {
    pub source: &'static str,
    pub cost_gbp: f64,
    pub p_ess_mw: Vec<f64>,
    pub soe: Vec<f64>,
    pub violations: usize,
}

/// The same policy, guard (the exact power flow, or the security network in `security`) and
/// optimiser through function calls.
pub fn in_process(policy: &str, steps: usize, security: Option<&Path>) -> Vec<Step> {
    let sc = Scenario::load(&scenario_path()).expect("the scenario");
    let spec: Spec = policy.parse().expect("a policy");
    let mut policy = spec.build().expect("building the policy");
    let layout = Env::new(&sc, PeriodName::Test).expect("an environment").layout();
    in_process_with(steps, security, &mut |step, obs, p| policy.act(&Observation { step, obs, layout }, p))
}

/// [`in_process()`] with the agent as a function `propose(step, obs, out)`.
pub fn in_process_with(steps: usize, security: Option<&Path>, propose: &mut dyn FnMut(u64, &[f64], &mut [f64])) -> Vec<Step> {
    let sc = Scenario::load(&scenario_path()).expect("the scenario");
    let assessor = Assessor::load(security, &sc).expect("the assessor");
    let mut guard = Guard::new(&sc, PeriodName::Test, assessor, Mode::Verified).expect("the guard");
    let mut opt = LocalSolver::new(&sc).expect("the solver");
    let mut out = Vec::new();
    in_process::run(&mut guard, steps, &mut opt, propose, &mut |s| {
        out.push(Step {
            source: s.decision.source.name(),
            cost_gbp: s.result.cost_gbp,
            p_ess_mw: s.decision.p_ess_mw.clone(),
            soe: s.soe.to_vec(),
            violations: s.result.violations,
        })
    })
    .expect("the in-process run");
    out
}

/// Asserts that a co-simulated trace is, bit for bit, the in-process run.
pub fn assert_same(trace: &[Row], reference: &[Step]) {
    assert_eq!(trace.len(), reference.len(), "number of steps");
    for (i, (r, s)) in trace.iter().zip(reference).enumerate() {
        assert_eq!(r["source"], s.source, "step {i}: provenance");
        assert_eq!(num(r, "cost_gbp").to_bits(), s.cost_gbp.to_bits(), "step {i}: cost {} vs {}", r["cost_gbp"], s.cost_gbp);
        for k in 0..s.soe.len() {
            let (p, soe) = (num(r, &format!("p_ess_mw_{}", k + 1)), num(r, &format!("soe_{}", k + 1)));
            assert_eq!(p.to_bits(), s.p_ess_mw[k].to_bits(), "step {i}: ESS {} power {p} vs {}", k + 1, s.p_ess_mw[k]);
            assert_eq!(soe.to_bits(), s.soe[k].to_bits(), "step {i}: ESS {} SoE {soe} vs {}", k + 1, s.soe[k]);
        }
    }
}

/// Provenance counts of a summary: (agent, optimiser, hold).
pub fn commands(summary: &Value) -> (u64, u64, u64) {
    let c = &summary["commands"];
    (c["agent"].as_u64().unwrap(), c["optimiser"].as_u64().unwrap(), c["hold"].as_u64().unwrap())
}

/// Runs `sa2co swap`, asserting it succeeded; returns its output.
pub fn swap(run_id: &str, agent: &str) -> String {
    let out = Command::new(bin("sa2co")).args(["swap", "--run", run_id, "--agent", agent]).output().expect("running sa2co swap");
    let text = format!("{}{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
    assert!(out.status.success(), "sa2co swap failed: {text}");
    text
}

/// Writes a frozen security network into `dir` that predicts, for every high-risk bus,
/// V = 1 − 0.05 · (net load of the feeder, ESS charging included) / `threshold_mw`: with the
/// limits at 0.95..1.05 p.u. and no margin, it flags exactly the proposals that put the net load
/// above the threshold. A one-layer network, so the test knows its verdicts without training one.
pub fn write_load_threshold_network(dir: &Path, threshold_mw: f64) {
    let sc = Scenario::load(&scenario_path()).expect("the scenario");
    let n_bus = sc.network.n_bus();
    let risk_bus = vec![n_bus - 1];
    let meta = SecurityMeta {
        risk_bus_id: risk_bus.iter().map(|&i| sc.network.buses[i].id).collect(),
        risk_bus,
        in_mean: vec![0.0; 2 * n_bus],
        in_std: vec![1.0; 2 * n_bus],
        out_scale: 0.05 / threshold_mw,
        margin_pu: 0.0,
        rmse_pu: 0.0,
        layers: 1,
    };
    // y = Σ −P_inj: loads and charging are negative injections.
    let w: Vec<f32> = (0..2 * n_bus).map(|i| if i < n_bus { -1.0 } else { 0.0 }).collect();
    let bytes = |v: &[f32]| v.iter().flat_map(|x| x.to_le_bytes()).collect::<Vec<u8>>();
    let (wb, bb) = (bytes(&w), bytes(&[0.0]));
    let tensors =
        [("l1.weight", TensorView::new(Dtype::F32, vec![1, 2 * n_bus], &wb).expect("a weight view")), ("l1.bias", TensorView::new(Dtype::F32, vec![1], &bb).expect("a bias view"))];
    std::fs::create_dir_all(dir).expect("the security folder");
    safetensors::serialize_to_file(tensors, &None, &dir.join("security.safetensors")).expect("writing the weights");
    std::fs::write(dir.join("security.json"), serde_json::to_string(&meta).expect("meta as JSON")).expect("writing security.json");
}

/// The feeder's net load (MW, ESS idle) in each of the first `steps` test-period hours.
pub fn idle_net_load_mw(steps: usize) -> Vec<f64> {
    let sc = Scenario::load(&scenario_path()).expect("the scenario");
    let mut env = Env::new(&sc, PeriodName::Test).expect("an environment");
    let idle = vec![0.0; sc.ess.len()];
    (0..steps)
        .map(|_| {
            let load = -env.base_injections().p_mw.iter().sum::<f64>();
            env.step(&idle).expect("an idle step");
            load
        })
        .collect()
}

/// Writes an untrained SAC policy into `dir`, in the layout `sa2co train` writes `<out>/policy/`
/// (`sac.json` and the actor's three layers in safetensors): weights drawn as PyTorch initialises
/// a linear layer, uniform in ±1/√fan-in, from a fixed seed. A policy whose verdicts nobody tuned.
pub fn write_untrained_policy(dir: &Path) {
    let sc = Scenario::load(&scenario_path()).expect("the scenario");
    let layout = Env::new(&sc, PeriodName::Test).expect("an environment").layout();
    let cfg = SacConfig { hidden: 32, ..SacConfig::default() };
    let (obs, act, hidden) = (layout.len(), layout.n_ess, cfg.hidden as usize);
    // SplitMix64: a few lines of a fixed, well-mixed stream, so no RNG crate is needed here.
    let mut state = 4u64;
    let mut uniform = move || {
        state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = state;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
    };
    let mut named: Vec<(String, Vec<usize>, Vec<u8>)> = Vec::new();
    for (k, n_in, n_out) in [(1, obs, hidden), (2, hidden, hidden), (3, hidden, 2 * act)] {
        let bound = 1.0 / (n_in as f64).sqrt();
        for (what, shape) in [("weight", vec![n_out, n_in]), ("bias", vec![n_out])] {
            let bytes = (0..shape.iter().product::<usize>()).flat_map(|_| ((bound * uniform()) as f32).to_le_bytes()).collect();
            named.push((format!("actor.l{k}.{what}"), shape, bytes));
        }
    }
    let views: Vec<(&str, TensorView)> = named.iter().map(|(n, shape, b)| (n.as_str(), TensorView::new(Dtype::F32, shape.clone(), b).expect("a tensor view"))).collect();
    let files = PolicyFolder::new(dir);
    std::fs::create_dir_all(dir).expect("the policy folder");
    safetensors::serialize_to_file(views, &None, &files.actor()).expect("writing the actor");
    let meta = serde_json::json!({ "obs_dim": obs, "act_dim": act, "cfg": cfg, "norm": ObsNorm::new(obs, None, None), "updates": 0 });
    std::fs::write(files.meta(), serde_json::to_string_pretty(&meta).expect("sac.json")).expect("writing sac.json");
}
