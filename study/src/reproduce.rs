//! `sa2co reproduce`: Table III, its ablations and the figures for one scenario, from training
//! runs to `results/<scenario>/`.
//!
//! Each learning algorithm is trained once per seed by `sa2co train` as a child process (one core
//! each, `--jobs` at once; a complete run folder is reused and a stopped one resumed, so the
//! command can be run again after an interruption), then every run and both baselines are scored
//! by `sa2co eval` over the test period. Everything written says which command, revision and
//! machine made it.

use crate::eval::{evaluate, write_trace, EvalArgs, EvalReport, Row, TraceRow, DEFAULT_EXACT_BAND_PU};
use crate::sac_flags::LearnerArgs;
use anyhow::{bail, Context, Result};
use sa2co_agent::policy::Precision;
use sa2co_agent::train::{read_metrics, Algo, EpisodeMetrics, TrainConfig};
use sa2co_core::guard::GuardFlags;
use sa2co_core::{Fallback, Mode, Reserve};
use sa2co_sim::{PeriodName, Scenario};
use sa2co_store::{atomic, RunFolder};
use serde::Serialize;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

#[derive(clap::Args)]
pub struct ReproduceArgs {
    /// Scenario file (TOML), e.g. scenarios/ieee33.toml.
    #[arg(long)]
    scenario: PathBuf,
    /// Training seeds per algorithm: 0..SEEDS.
    #[arg(long, default_value_t = 5)]
    seeds: u64,
    /// Episodes per training run (Table II: 300).
    #[arg(long, default_value_t = 300)]
    episodes: usize,
    /// Learning algorithms to train and score; uncontrolled and optimization always run.
    #[arg(long, value_delimiter = ',', default_value = "sac,csac,acpf-sac,sa2co")]
    algos: Vec<Algo>,
    /// Seeds 0..N of the actor taught by the MPC (`sa2co teach` with its defaults and the SAC
    /// flags given here; one labelling thread each), scored as the row "taught".
    #[arg(long, default_value_t = 0)]
    taught_seeds: u64,
    /// `sa2co teach --rounds` of the taught runs (default: teach's).
    #[arg(long)]
    teach_rounds: Option<usize>,
    /// `sa2co teach --situations` of the taught runs (default: teach's).
    #[arg(long)]
    teach_situations: Option<usize>,
    /// Teach from every day before the test period (`sa2co teach --history`), not only the
    /// training days: the runs are `taught-history-sK`, the row "SA2CO + MPC teacher, days
    /// before the test (DAgger)", beside the other taught row when merged.
    #[arg(long)]
    teach_history: bool,
    /// SAC's settings, passed to `sa2co train` and `sa2co teach` (defaults: Table II's).
    #[command(flatten)]
    learner: LearnerArgs,
    /// Training runs at once (each takes one core).
    #[arg(long, default_value_t = 2)]
    jobs: usize,
    /// Training run folders (default `runs/reproduce/<scenario>`): complete ones are reused, stopped ones resumed.
    #[arg(long)]
    runs: Option<PathBuf>,
    /// Tables, figures and per-run reports (default `results/<scenario>`).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Add the learners' and taught rows this call scores to the table3 already in --out (a row
    /// of the same name is replaced, the others kept, the baselines not scored again) and leave
    /// its ablations and figures as they are: for adding a row beside runs made elsewhere.
    #[arg(long)]
    merge: bool,
}

/// One training run: its folder and what its metrics say.
pub struct TrainedRun {
    pub algo: Algo,
    pub seed: u64,
    pub dir: PathBuf,
    pub metrics: Vec<EpisodeMetrics>,
}

impl TrainedRun {
    fn training_min(&self) -> f64 {
        self.metrics.iter().map(|m| m.wall_s).sum::<f64>() / 60.0
    }
    /// Unsafe proposals over training: judged by the guard, or, unguarded, executed.
    pub fn unsafe_proposals(m: &EpisodeMetrics, algo: Algo) -> usize {
        if algo.unguarded() {
            m.unsafe_executed
        } else {
            m.unsafe_proposals
        }
    }
}

use sa2co_report::read_rows;
/// A row of Table III (or of the ablation table): the report crate's, so that what is written
/// here and what the README and the book render from it are one type and one format.
pub use sa2co_report::{Row as TableRow, Stat};

fn row(algorithm: &str, reports: &[&EvalReport], trained: &[&TrainedRun]) -> TableRow {
    let st = |f: &dyn Fn(&EvalReport) -> Option<f64>| Stat::of(&reports.iter().filter_map(|r| f(r)).collect::<Vec<_>>());
    let tr = |f: &dyn Fn(&TrainedRun) -> f64| Stat::of(&trained.iter().map(|t| f(t)).collect::<Vec<_>>());
    TableRow {
        algorithm: algorithm.into(),
        runs: reports.len(),
        episodes: trained.first().map(|t| t.metrics.len()),
        training_min: tr(&|t| t.training_min()),
        decision_us_p50: st(&|r| r.decision_us_p50),
        decision_us_p99: st(&|r| r.decision_us_p99),
        cost_per_day: st(&|r| Some(r.cost_per_day)),
        improvement_pct: st(&|r| Some(r.improvement_pct)),
        unsafe_executed_training: tr(&|t| t.metrics.iter().map(|m| m.unsafe_executed).sum::<usize>() as f64),
        unsafe_proposals_training: tr(&|t| t.metrics.iter().map(|m| TrainedRun::unsafe_proposals(m, t.algo)).sum::<usize>() as f64),
        unsafe_executed_test: st(&|r| Some(r.unsafe_executed as f64)),
        overrides_test: st(&|r| Some(r.overrides as f64)),
        infeasible_test: st(&|r| Some(r.infeasible as f64)),
        exact_checks_test: st(&|r| r.guard.as_ref().is_some_and(|g| g.mode != Mode::Unguarded).then_some(r.exact_checks as f64)),
        min_vm_pu: reports.iter().map(|r| r.min_vm_pu).fold(f64::INFINITY, f64::min),
        max_vm_pu: reports.iter().map(|r| r.max_vm_pu).fold(f64::NEG_INFINITY, f64::max),
    }
}

fn csv_of(rows: &[TableRow]) -> Result<Vec<u8>> {
    let mut w = csv::Writer::from_writer(Vec::new());
    let cols = [
        "training_min",
        "decision_us_p50",
        "decision_us_p99",
        "cost_per_day",
        "improvement_pct",
        "unsafe_executed_training",
        "unsafe_proposals_training",
        "unsafe_executed_test",
        "overrides_test",
        "infeasible_test",
        "exact_checks_test",
    ];
    let mut head = vec!["algorithm".to_string(), "runs".into(), "episodes".into()];
    for c in cols {
        head.push(format!("{c}_mean"));
        head.push(format!("{c}_std"));
    }
    head.extend(["min_vm_pu".into(), "max_vm_pu".into()]);
    w.write_record(&head)?;
    for r in rows {
        let v = serde_json::to_value(r)?;
        let mut rec = vec![r.algorithm.clone(), r.runs.to_string(), r.episodes.map(|e| e.to_string()).unwrap_or_default()];
        for c in cols {
            for k in ["mean", "std"] {
                rec.push(v[c].get(k).map(|x| x.to_string()).unwrap_or_default());
            }
        }
        rec.extend([r.min_vm_pu.to_string(), r.max_vm_pu.to_string()]);
        w.write_record(&rec)?;
    }
    Ok(w.into_inner()?)
}

/// A run folder's state: how `sa2co train` continues it.
enum RunState {
    Complete,
    Resume,
    Fresh,
}

fn run_state(dir: &Path, algo: Algo, seed: u64, episodes: usize, learner: &LearnerArgs) -> Result<RunState> {
    let run = RunFolder::new(dir);
    if !run.config().is_file() {
        return Ok(RunState::Fresh);
    }
    let cfg = TrainConfig::load(dir)?;
    let differs = learner.differences(&cfg.sac);
    if cfg.algo != algo || cfg.seed != seed || !differs.is_empty() {
        bail!(
            "{}: a run of {:?} seed {}{}, not {algo:?} seed {seed} with these settings; move it or give another --runs",
            dir.display(),
            cfg.algo,
            cfg.seed,
            if differs.is_empty() { String::new() } else { format!(" made with {}", differs.join(", ")) }
        );
    }
    if cfg.episodes > episodes {
        bail!("{}: a run of {} episodes, more than --episodes {episodes}; give --episodes {} or another --runs", dir.display(), cfg.episodes, cfg.episodes);
    }
    let done = if run.metrics().is_file() { read_metrics(dir, usize::MAX)?.len() } else { 0 };
    Ok(match (done == episodes && cfg.episodes == episodes && run.policy().exists(), run.checkpoint().dir().is_dir()) {
        (true, _) => RunState::Complete,
        (false, true) => RunState::Resume,
        (false, false) => RunState::Fresh,
    })
}

/// A taught run folder is complete when `sa2co teach` wrote its rounds and policy (a stopped
/// one resumes from the rounds it labelled).
fn taught_complete(dir: &Path) -> bool {
    dir.join("rounds.json").is_file() && RunFolder::new(dir).policy().exists()
}

/// The taught runs' label: their folders' and reports' prefix, and the manifest's key.
fn taught_label(a: &ReproduceArgs) -> &'static str {
    if a.teach_history {
        "taught-history"
    } else {
        "taught"
    }
}

/// A taught run's folder.
fn taught_dir(a: &ReproduceArgs, runs: &Path, seed: u64) -> PathBuf {
    runs.join(format!("{}-s{seed}", taught_label(a)))
}

/// Trains and teaches every missing run, `jobs` at once, each logging to `<run folder>.log`.
fn train_all(a: &ReproduceArgs, runs: &Path) -> Result<()> {
    let me = std::env::current_exe().context("locating the sa2co binary")?;
    // (the child's arguments, its run folder)
    let mut todo: Vec<(Vec<std::ffi::OsString>, PathBuf)> = Vec::new();
    let os = |v: &[&str]| v.iter().map(std::ffi::OsString::from).collect::<Vec<_>>();
    for seed in 0..a.seeds {
        for &algo in &a.algos {
            let dir = runs.join(format!("{}-s{seed}", Row::Rl(algo)));
            let resume = match run_state(&dir, algo, seed, a.episodes, &a.learner)? {
                RunState::Complete => continue,
                s => matches!(s, RunState::Resume),
            };
            let mut args = os(&["train", "--algo", &Row::Rl(algo).to_string(), "--episodes", &a.episodes.to_string(), "--seed", &seed.to_string()]);
            args.extend(resume.then(|| "--resume".into()));
            todo.push((args, dir));
        }
    }
    let trains = todo.len();
    for seed in 0..a.taught_seeds {
        let dir = taught_dir(a, runs, seed);
        if !taught_complete(&dir) {
            let mut args = os(&["teach", "--threads", "1", "--seed", &seed.to_string()]);
            args.extend(dir.join("labels").is_dir().then(|| "--resume".into()));
            args.extend(a.teach_history.then(|| "--history".into()));
            for (flag, v) in [("--rounds", a.teach_rounds), ("--situations", a.teach_situations)] {
                if let Some(v) = v {
                    args.extend(os(&[flag, &v.to_string()]));
                }
            }
            todo.push((args, dir));
        }
    }
    let total = todo.len();
    if trains > 0 {
        eprintln!("sa2co reproduce: {trains} training runs of {} episodes, {} at once (logs beside each run folder)", a.episodes, a.jobs.max(1));
    }
    if total > trains {
        eprintln!("sa2co reproduce: {} taught runs (sa2co teach), beside them", total - trains);
    }
    let mut running: Vec<(Child, String, Instant)> = Vec::new();
    let mut failed = Vec::new();
    let mut done = 0;
    let mut queue = todo.into_iter();
    loop {
        while running.len() < a.jobs.max(1) {
            let Some((args, dir)) = queue.next() else { break };
            std::fs::create_dir_all(runs)?;
            // Appended, so that a resumed run's log keeps the rounds before the interruption.
            let log = std::fs::OpenOptions::new().create(true).append(true).open(dir.with_extension("log")).with_context(|| format!("opening {}.log", dir.display()))?;
            let mut cmd = Command::new(&me);
            cmd.args(&args).arg("--scenario").arg(&a.scenario).arg("--out").arg(&dir).args(a.learner.to_args());
            let child = cmd.stdout(log.try_clone()?).stderr(log).stdin(Stdio::null()).spawn().context("starting sa2co")?;
            running.push((child, dir.display().to_string(), Instant::now()));
        }
        if running.is_empty() {
            break;
        }
        std::thread::sleep(Duration::from_millis(500));
        let mut k = 0;
        while k < running.len() {
            if let Some(st) = running[k].0.try_wait()? {
                let (_, name, t0) = running.swap_remove(k);
                done += 1;
                if st.success() {
                    eprintln!("  [{done}/{total}] trained {name} in {:.1} min", t0.elapsed().as_secs_f64() / 60.0);
                } else {
                    eprintln!("  [{done}/{total}] {name} failed ({st}); see {name}.log");
                    failed.push(name);
                }
            } else {
                k += 1;
            }
        }
    }
    if !failed.is_empty() {
        bail!("training failed for {} (logs beside them); run the same command again to resume them", failed.join(", "));
    }
    Ok(())
}

#[derive(Serialize)]
struct Manifest {
    command: String,
    /// The commit the binary was built from (uncommitted changes, if any, are not recorded).
    build_revision: String,
    /// The work tree `reproduce` ran in ("unknown" outside one).
    git_revision: String,
    git_dirty: bool,
    machine: String,
    cores: usize,
    finished_utc: String,
    scenario: String,
    seeds: u64,
    episodes: usize,
    algos: Vec<String>,
    runs_folder: String,
    /// Why a row may differ from the paper's schedule (Table II: 300 episodes, 5 seeds here).
    notes: Vec<String>,
    /// SAC's settings, as `sa2co train` flags.
    learner: String,
    /// Each SA2CO seed over the validation period, and the best: the one to ship.
    sa2co_validation: Vec<SeedScore>,
    sa2co_best_seed_on_validation: Option<u64>,
    /// The same for the taught actor's seeds ([`taught_entries`]).
    #[serde(flatten)]
    taught: serde_json::Map<String, serde_json::Value>,
}

#[derive(Serialize)]
struct SeedScore {
    seed: u64,
    improvement_pct: f64,
}

fn git(args: &[&str]) -> Option<String> {
    let o = Command::new("git").args(args).output().ok()?;
    o.status.success().then(|| String::from_utf8_lossy(&o.stdout).trim().to_string())
}

fn machine() -> String {
    let cpu =
        std::fs::read_to_string("/proc/cpuinfo").ok().and_then(|s| s.lines().find(|l| l.starts_with("model name")).and_then(|l| l.split(':').nth(1)).map(|s| s.trim().to_string()));
    let mem = std::fs::read_to_string("/proc/meminfo").ok().and_then(|s| s.lines().next().and_then(|l| l.split_whitespace().nth(1)).and_then(|kb| kb.parse::<f64>().ok()));
    format!("{}, {:.0} GiB", cpu.unwrap_or_else(|| "unknown CPU".into()), mem.unwrap_or(0.0) / 1048576.0)
}

/// Table III's guard for each row, named: the paper's SA2CO judges by its network alone, ACPF-SAC
/// and the taught actor by the exact power flow, SAC, CSAC and MPC execute their own commands.
/// The paper's algorithms replace an unsafe proposal by eq. 26's cheapest command and hold no
/// reserve; the taught actor has the product's default guard (the safe command closest to its
/// proposal, and the reserve).
fn table3_guard(algo: Row) -> GuardFlags {
    let mode = match algo {
        Row::Rl(Algo::Sa2co) => Mode::Paper,
        Row::Rl(Algo::AcpfSac) | Row::Taught => Mode::Verified,
        _ => Mode::Unguarded,
    };
    let assessor = if algo == Row::Rl(Algo::Sa2co) { "network" } else { "exact" };
    let (fallback, reserve) = if algo == Row::Taught { (Fallback::default(), Reserve::default()) } else { (Fallback::Cost, Reserve::Off) };
    GuardFlags { assessor: assessor.into(), guard_mode: mode, fallback, reserve, ..GuardFlags::default() }
}

fn eval_args(a: &ReproduceArgs, algo: Row, checkpoint: Option<PathBuf>) -> EvalArgs {
    let guard = match algo {
        Row::Uncontrolled | Row::Optimization => GuardFlags::default(),
        _ => table3_guard(algo),
    };
    EvalArgs {
        scenario: a.scenario.clone(),
        stress: Default::default(),
        algo,
        run_folder: checkpoint,
        period: PeriodName::Test,
        // Table III is the paper's algorithm; the verified guard is an ablation row beside it.
        guard,
        actor: Precision::F32,
        json: None,
        trace: None,
    }
}

pub fn reproduce(a: ReproduceArgs) -> Result<()> {
    let sc = Scenario::load(&a.scenario).with_context(|| format!("loading scenario {}", a.scenario.display()))?;
    let runs = a.runs.clone().unwrap_or_else(|| PathBuf::from(format!("runs/reproduce/{}", sc.name)));
    let out = a.out.clone().unwrap_or_else(|| PathBuf::from(format!("results/{}", sc.name)));
    anyhow::ensure!(
        a.merge || cfg!(feature = "figures"),
        "a whole reproduction trains and draws its figures, and this sa2co was built without either: `scripts/sa2co reproduce …` builds with cargo's `train` feature"
    );
    train_all(&a, &runs)?;

    let mut trained = Vec::new();
    for seed in 0..a.seeds {
        for &algo in &a.algos {
            let dir = runs.join(format!("{}-s{seed}", Row::Rl(algo)));
            trained.push(TrainedRun { algo, seed, metrics: read_metrics(&dir, a.episodes)?, dir });
        }
    }
    std::fs::create_dir_all(out.join("eval"))?;
    let scored = score_all(&a, &sc, &runs, &out, &trained)?;
    let table = write_tables(&a, &runs, &out, &scored, &trained)?;
    if a.merge {
        merge_manifest(&a, &out, &scored)?;
        println!("{}", sa2co_report::table_markdown(&table, false));
        println!("rows added to {} (table3.md/.csv/.json, eval/, manifest.json's merges)", out.display());
        return Ok(());
    }

    #[cfg(feature = "figures")]
    let figs = draw_figures(&a, &sc, &out, &trained, &scored)?;
    // Refused at the start: a build without figures does not get this far.
    #[cfg(not(feature = "figures"))]
    let figs = Vec::new();

    write_manifest(&a, &out, &runs, &scored, &trained, figs)?;
    println!("{}", sa2co_report::table_markdown(&table, false));
    println!("results in {} (table3.md/.csv/.json, ablations, figures, eval/, manifest.json)", out.display());
    Ok(())
}

/// The figures of a reproduction: learning curves, unsafe proposals per episode, dispatch days.
#[cfg(feature = "figures")]
fn draw_figures(a: &ReproduceArgs, sc: &Scenario, out: &Path, trained: &[TrainedRun], scored: &Scored) -> Result<Vec<String>> {
    let runs_of = |algo: Algo| -> Vec<&TrainedRun> { trained.iter().filter(|t| t.algo == algo).collect() };
    let curves: Vec<(String, Vec<Vec<EpisodeMetrics>>)> = a
        .algos
        .iter()
        .map(|&algo| (display_name(algo).to_string(), runs_of(algo).iter().map(|t| t.metrics.clone()).collect()))
        .filter(|(_, v): &(String, Vec<_>)| !v.is_empty())
        .collect();
    let unsafe_curves: Vec<(String, Vec<Vec<f64>>)> = a
        .algos
        .iter()
        .map(|&algo| (display_name(algo).to_string(), runs_of(algo).iter().map(|t| t.metrics.iter().map(|m| TrainedRun::unsafe_proposals(m, algo) as f64).collect()).collect()))
        .collect();
    let pretty = |label: &str| -> String {
        match label.parse::<Row>() {
            Ok(Row::Rl(algo)) => display_name(algo).to_string(),
            Ok(Row::Uncontrolled) => "Uncontrolled".into(),
            Ok(Row::Optimization) => "Optimization".into(),
            Ok(Row::Mpc) => "MPC".into(),
            _ => label.to_string(),
        }
    };
    let traces: Vec<(String, Vec<TraceRow>)> = scored.traces.iter().map(|(l, t)| (pretty(l), t.clone())).collect();
    let dispatch = traces.iter().rev().find(|(l, _)| l == "SA2CO").or_else(|| traces.last()).map(|(l, t)| (l.clone(), t.clone()));
    crate::figures::draw_all(sc, out, &curves, &unsafe_curves, &traces, dispatch.as_ref())
}

/// Table III's name of a learner.
fn display_name(algo: Algo) -> &'static str {
    match algo {
        Algo::Sac => "SAC",
        Algo::AcpfSac => "ACPF-SAC",
        Algo::Csac => "CSAC",
        Algo::Sa2co => "SA2CO",
    }
}

/// Every evaluation of a reproduction, each also written to `eval/<label>.json`.
struct Scored {
    /// (row, variant: "" or an ablation's name, report)
    reports: Vec<(String, &'static str, EvalReport)>,
    /// The traces of the rows the figures draw.
    traces: Vec<(String, Vec<TraceRow>)>,
    /// The shipped model's run folder, where the scenario has one.
    shipped: Option<PathBuf>,
}

impl Scored {
    fn variant(&self, row: &str, v: &str) -> Vec<&EvalReport> {
        self.reports.iter().filter(|(r, x, _)| r == row && *x == v).map(|(_, _, r)| r).collect()
    }
}

/// Scores the baselines and every trained run over the test period (SA2CO with its guard
/// ablations too), SA2CO's seeds over the validation period, and the shipped model.
fn score_all(a: &ReproduceArgs, sc: &Scenario, runs: &Path, out: &Path, trained: &[TrainedRun]) -> Result<Scored> {
    let mut scored = Scored { reports: Vec::new(), traces: Vec::new(), shipped: None };
    let mut score = |row: String, seed: Option<u64>, variant: &'static str, args: EvalArgs, keep_trace: bool| -> Result<()> {
        let label = format!("{row}{}{}{variant}", seed.map(|s| format!("-s{s}")).unwrap_or_default(), if variant.is_empty() { "" } else { "-" });
        let (r, t) = evaluate(&args, sc).with_context(|| format!("evaluating {label}"))?;
        eprintln!("  {label}: {:.2} £/day ({:+.2} %), {} unsafe executed", r.cost_per_day, r.improvement_pct, r.unsafe_executed);
        atomic::write_bytes(&out.join("eval").join(format!("{label}.json")), serde_json::to_string_pretty(&r)?.as_bytes())?;
        if keep_trace {
            write_trace(&runs.join(format!("trace-{label}.csv")), sc, &t)?;
            scored.traces.push((row.clone(), t));
        }
        scored.reports.push((row, variant, r));
        Ok(())
    };
    eprintln!("sa2co reproduce: scoring over the test period");
    if !a.merge {
        score("uncontrolled".into(), None, "", eval_args(a, Row::Uncontrolled, None), true)?;
        score("optimization".into(), None, "", eval_args(a, Row::Optimization, None), true)?;
        score("mpc".into(), None, "", eval_args(a, Row::Mpc, None), true)?;
    }
    for t in trained {
        let (row, base) = (Row::Rl(t.algo).to_string(), eval_args(a, Row::Rl(t.algo), Some(t.dir.clone())));
        score(row.clone(), Some(t.seed), "", base.clone(), t.seed == 0)?;
        if t.algo == Algo::Sa2co {
            let with = |g: GuardFlags| EvalArgs { guard: g, ..base.clone() };
            let verified = GuardFlags { guard_mode: Mode::Verified, ..base.guard.clone() };
            score(row.clone(), Some(t.seed), "verified", with(verified.clone()), false)?;
            score(row.clone(), Some(t.seed), "hybrid", with(GuardFlags { exact_band: Some(DEFAULT_EXACT_BAND_PU), ..verified.clone() }), false)?;
            score(row.clone(), Some(t.seed), "exact", with(GuardFlags { assessor: "exact".into(), ..verified }), false)?;
            score(row.clone(), Some(t.seed), "project", with(GuardFlags { fallback: Fallback::Project, ..base.guard.clone() }), false)?;
        }
    }
    // The seed to ship is chosen here, on held-out days, never on the test period.
    if a.algos.contains(&Algo::Sa2co) && sc.validation.is_some() {
        eprintln!("sa2co reproduce: scoring SA2CO over the validation period");
        for t in trained.iter().filter(|t| t.algo == Algo::Sa2co) {
            let args = EvalArgs { period: PeriodName::Validation, ..eval_args(a, Row::Rl(Algo::Sa2co), Some(t.dir.clone())) };
            score("sa2co".into(), Some(t.seed), "validation", args, false)?;
        }
    }
    for seed in 0..a.taught_seeds {
        let dir = taught_dir(a, runs, seed);
        score(taught_label(a).into(), Some(seed), "", eval_args(a, Row::Taught, Some(dir.clone())), false)?;
        if sc.validation.is_some() {
            score(taught_label(a).into(), Some(seed), "validation", EvalArgs { period: PeriodName::Validation, ..eval_args(a, Row::Taught, Some(dir)) }, false)?;
        }
    }
    // Scored with a merge too: the model shipped may have changed since the table was made.
    let shipped = crate::eval::checkpoint_dir(&eval_args(a, Row::Rl(Algo::Sa2co), None)).ok().flatten();
    if let Some(dir) = &shipped {
        score("sa2co-shipped".into(), None, "", eval_args(a, Row::Rl(Algo::Sa2co), Some(dir.clone())), false)?;
    }
    scored.shipped = shipped;
    Ok(scored)
}

/// Table III (and SA2CO's guard ablations) from the scores; returns Table III's rows.
fn write_tables(a: &ReproduceArgs, runs: &Path, out: &Path, scored: &Scored, trained: &[TrainedRun]) -> Result<Vec<TableRow>> {
    let pick = |row: &str| scored.variant(row, "");
    let runs_of = |algo: Algo| -> Vec<&TrainedRun> { trained.iter().filter(|t| t.algo == algo).collect() };
    let mut table = if a.merge {
        Vec::new()
    } else {
        vec![
            row("Uncontrolled", &pick("uncontrolled"), &[]),
            row("Optimization (perfect foresight)", &pick("optimization"), &[]),
            row("MPC (persistence forecasts)", &pick("mpc"), &[]),
        ]
    };
    for algo in [Algo::Sac, Algo::AcpfSac, Algo::Csac, Algo::Sa2co] {
        if a.algos.contains(&algo) {
            table.push(row(display_name(algo), &pick(&Row::Rl(algo).to_string()), &runs_of(algo)));
        }
    }
    if a.taught_seeds > 0 {
        // Teaching's time: the teacher's solves (labelling) and the fits, per seed.
        let minutes = (0..a.taught_seeds).map(|seed| taught_minutes(&taught_dir(a, runs, seed))).collect::<Result<Vec<_>>>()?;
        let name = if a.teach_history { "SA2CO + MPC teacher, days before the test (DAgger)" } else { "SA2CO + MPC teacher (DAgger)" };
        table.push(TableRow { training_min: Stat::of(&minutes), ..row(name, &pick(taught_label(a)), &[]) });
    }
    if let Some(dir) = &scored.shipped {
        // A taught actor (`sa2co teach`, its rounds.json) or a trained one.
        if dir.join("rounds.json").is_file() {
            let minutes = taught_minutes(dir)?;
            table.push(TableRow {
                training_min: Stat::of(&[minutes]),
                ..row(&format!("SA2CO + MPC teacher, {SHIPPED} ({})", sa2co_store::shown(dir)), &pick("sa2co-shipped"), &[])
            });
        } else {
            let cfg = TrainConfig::load(dir)?;
            let metrics = read_metrics(dir, cfg.episodes)?;
            let t = TrainedRun { algo: Algo::Sa2co, seed: cfg.seed, dir: dir.clone(), metrics };
            table.push(row(&format!("SA2CO, {SHIPPED} ({})", sa2co_store::shown(dir)), &pick("sa2co-shipped"), &[&t]));
        }
    }
    if a.merge {
        table = merged(read_rows(&out.join("table3.json"))?, table.into_iter().filter(|r| r.runs > 0).collect());
    }
    write_table(out, "table3", &table, false)?;

    if a.algos.contains(&Algo::Sa2co) && !a.merge {
        let (sa, with) = (runs_of(Algo::Sa2co), |v: &str| scored.variant("sa2co", v));
        let abl = vec![
            row("network guard alone, cost fallback (the paper's SA2CO)", &with(""), &sa),
            row("network guard, every command verified by the exact power flow (the default)", &with("verified"), &sa),
            row(&format!("verified, and the exact power flow within {DEFAULT_EXACT_BAND_PU} p.u. of a limit"), &with("hybrid"), &sa),
            row("exact AC power flow guard", &with("exact"), &sa),
            row("network guard alone, project fallback", &with("project"), &sa),
        ];
        write_table(out, "ablations", &abl, true)?;
    }
    Ok(table)
}

/// How the shipped model's row is named in Table III, after what it is.
const SHIPPED: &str = "shipped model";

fn is_shipped(r: &TableRow) -> bool {
    r.algorithm.contains(&format!(", {SHIPPED} ("))
}

/// `old` with each row of `new` in place of the row of the same name (the shipped model's in
/// place of the shipped model's, whatever it was), or, when there is none, before the shipped
/// model's row (at the end without one).
fn merged(mut old: Vec<TableRow>, new: Vec<TableRow>) -> Vec<TableRow> {
    for r in new {
        match old.iter().position(|o| o.algorithm == r.algorithm || (is_shipped(o) && is_shipped(&r))) {
            Some(i) => old[i] = r,
            None => {
                let at = old.iter().position(is_shipped).unwrap_or(old.len());
                old.insert(at, r);
            }
        }
    }
    old
}

/// Minutes a taught run spent labelling and fitting (its `rounds.json`).
fn taught_minutes(dir: &Path) -> Result<f64> {
    let path = dir.join("rounds.json");
    let rounds: Vec<serde_json::Value> =
        serde_json::from_str(&std::fs::read_to_string(&path).with_context(|| format!("reading {}", path.display()))?).with_context(|| format!("parsing {}", path.display()))?;
    let secs = |r: &serde_json::Value, k: &str| r[k].as_f64().with_context(|| format!("{}: a round without {k}", path.display()));
    Ok(rounds.iter().map(|r| Ok(secs(r, "label_s")? + secs(r, "fit_s")?)).sum::<Result<f64>>()? / 60.0)
}

/// The call as a user would type it: `sa2co` and its arguments. The binary's own path says
/// nothing of the run (its build is `build_revision`) and would be a path of this machine.
fn command_line() -> String {
    std::iter::once("sa2co".to_owned()).chain(std::env::args().skip(1)).collect::<Vec<_>>().join(" ")
}

/// What a merge adds to `manifest.json`: the taught seeds' validation scores and best seed, and
/// a record of the call among the manifest's `merges`.
fn merge_manifest(a: &ReproduceArgs, out: &Path, scored: &Scored) -> Result<()> {
    let path = out.join("manifest.json");
    let mut m: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&path).with_context(|| format!("reading {}", path.display()))?).with_context(|| format!("parsing {}", path.display()))?;
    let obj = m.as_object_mut().with_context(|| format!("{}: not a JSON object", path.display()))?;
    obj.extend(taught_entries(a, scored)?);
    let call = serde_json::json!({
        "command": command_line(),
        "build_revision": env!("SA2CO_BUILD_REVISION"),
        "machine": machine(),
        "finished_utc": now_utc(),
    });
    obj.entry("merges").or_insert_with(|| serde_json::json!([])).as_array_mut().with_context(|| format!("{}: merges is not a list", path.display()))?.push(call);
    atomic::write_bytes(&path, serde_json::to_string_pretty(&m)?.as_bytes())?;
    Ok(())
}

/// The taught seeds' savings over the validation period and the best seed, as the manifest names
/// them (`taught_validation`, `taught_best_seed_on_validation`; `taught_history_…` for the runs
/// taught from the history); none without taught seeds.
fn taught_entries(a: &ReproduceArgs, scored: &Scored) -> Result<serde_json::Map<String, serde_json::Value>> {
    let scores: Vec<SeedScore> =
        (0..a.taught_seeds).zip(scored.variant(taught_label(a), "validation")).map(|(seed, r)| SeedScore { seed, improvement_pct: r.improvement_pct }).collect();
    let mut m = serde_json::Map::new();
    if !scores.is_empty() {
        let key = taught_label(a).replace('-', "_");
        m.insert(format!("{key}_best_seed_on_validation"), serde_json::json!(best_seed(&scores)));
        m.insert(format!("{key}_validation"), serde_json::to_value(&scores)?);
    }
    Ok(m)
}

/// The seed that saves most: the one to ship.
fn best_seed(scores: &[SeedScore]) -> Option<u64> {
    scores.iter().max_by(|x, y| x.improvement_pct.total_cmp(&y.improvement_pct)).map(|s| s.seed)
}

/// Now, to the second, in UTC.
fn now_utc() -> String {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .ok()
        .and_then(|d| chrono::DateTime::from_timestamp(d.as_secs() as i64, 0))
        .map_or_else(|| "unknown".into(), |t| t.format("%Y-%m-%dT%H:%M:%SZ").to_string())
}

/// `manifest.json`: how the results were made (command, revision, machine) and the seed that
/// validation picks to ship.
fn write_manifest(a: &ReproduceArgs, out: &Path, runs: &Path, scored: &Scored, trained: &[TrainedRun], notes: Vec<String>) -> Result<()> {
    let validation: Vec<SeedScore> = scored
        .reports
        .iter()
        .filter(|(r, v, _)| r == "sa2co" && *v == "validation")
        .zip(trained.iter().filter(|t| t.algo == Algo::Sa2co))
        .map(|((_, _, r), t)| SeedScore { seed: t.seed, improvement_pct: r.improvement_pct })
        .collect();
    let best_on_validation = best_seed(&validation);
    let manifest = Manifest {
        learner: a.learner.to_args().join(" "),
        sa2co_validation: validation,
        sa2co_best_seed_on_validation: best_on_validation,
        taught: taught_entries(a, scored)?,
        command: command_line(),
        build_revision: env!("SA2CO_BUILD_REVISION").into(),
        git_revision: git(&["rev-parse", "HEAD"]).unwrap_or_else(|| "unknown".into()),
        git_dirty: git(&["status", "--porcelain", "--untracked-files=no"]).is_some_and(|s| !s.is_empty()),
        machine: machine(),
        cores: std::thread::available_parallelism().map_or(1, |n| n.get()),
        finished_utc: now_utc(),
        scenario: a.scenario.display().to_string(),
        seeds: a.seeds,
        episodes: a.episodes,
        algos: a.algos.iter().map(|&x| Row::Rl(x).to_string()).collect(),
        runs_folder: runs.display().to_string(),
        notes,
    };
    atomic::write_bytes(&out.join("manifest.json"), serde_json::to_string_pretty(&manifest)?.as_bytes())?;
    Ok(())
}

fn write_table(out: &Path, stem: &str, rows: &[TableRow], exact_checks: bool) -> Result<()> {
    atomic::write_bytes(&out.join(format!("{stem}.md")), sa2co_report::table_markdown(rows, exact_checks).as_bytes())?;
    atomic::write_bytes(&out.join(format!("{stem}.csv")), &csv_of(rows)?)?;
    atomic::write_bytes(&out.join(format!("{stem}.json")), serde_json::to_string_pretty(rows)?.as_bytes())?;
    Ok(())
}
