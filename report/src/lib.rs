//! sa2co-report: the result tables of the README and the book, rendered from the committed
//! results, never copied by hand.
//!
//! `sa2co reproduce` writes `results/<scenario>/table3.json` (one object per row of Table III),
//! `ablations.json` (the same rows for SA2CO's guard and fallback variants) and one report per
//! scored run in `eval/`. This crate reads them and renders markdown tables. A markdown file
//! asks for a table with a pair of comment markers, and [`update_markers`] rewrites what lies
//! between them:
//!
//! ```text
//! <!-- report:headline -->
//! (the table, generated)
//! <!-- /report -->
//! ```
//!
//! The kinds ([`render`]):
//!
//! | marker | table | read from |
//! |---|---|---|
//! | `report:headline` | the README's headline: ieee33's Table III rows, with ieee33-paper's saving beside them | `results/ieee33/table3.json`, `results/ieee33-paper/table3.json` |
//! | `report:table3 DIR` | Table III as `sa2co reproduce` writes it into `DIR/table3.md` | `DIR/table3.json` |
//! | `report:ablations DIR` | the ablation table (with the exact checks column) | `DIR/ablations.json` |
//! | `report:seeds DIR` | per seed: test saving, unsafe and overridden test hours, training | `DIR/eval/ALGO-sN.json` and each report's run folder's `metrics.csv` |
//!
//! `DIR` is relative to the repository root. Every path this crate reads is too, so the
//! committed results must not hold absolute paths ([`absolute_paths`] finds any).
//!
//! To rewrite every marked region of `README.md` and `docs/src/**/*.md` after new results:
//! `sa2co report` ([`report`]; `--check` lists the stale files and fails instead).

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::fs;
use std::path::{Path, PathBuf};

use anyhow::{anyhow, bail, Context, Result};
use serde::{Deserialize, Serialize};
use serde_json::Value;

/// Mean ± sample standard deviation over a row's runs, with the extremes (as `sa2co reproduce`
/// writes it).
#[derive(Debug, Clone, Copy, Serialize, Deserialize)]
pub struct Stat {
    pub mean: f64,
    pub std: f64,
    pub min: f64,
    pub max: f64,
    pub n: usize,
}

impl Stat {
    /// Over `xs` (sample std; 0 for one value); `None` for none.
    pub fn of(xs: &[f64]) -> Option<Stat> {
        let n = xs.len();
        if n == 0 {
            return None;
        }
        let mean = xs.iter().sum::<f64>() / n as f64;
        let var = if n > 1 { xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1) as f64 } else { 0.0 };
        Some(Stat { mean, std: var.sqrt(), min: xs.iter().cloned().fold(f64::INFINITY, f64::min), max: xs.iter().cloned().fold(f64::NEG_INFINITY, f64::max), n })
    }
}

/// One row of `table3.json` or `ablations.json`: what `sa2co reproduce` writes and this crate reads.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Row {
    pub algorithm: String,
    pub runs: usize,
    pub episodes: Option<usize>,
    pub training_min: Option<Stat>,
    pub decision_us_p50: Option<Stat>,
    pub decision_us_p99: Option<Stat>,
    pub cost_per_day: Option<Stat>,
    pub improvement_pct: Option<Stat>,
    pub unsafe_executed_training: Option<Stat>,
    pub unsafe_proposals_training: Option<Stat>,
    pub unsafe_executed_test: Option<Stat>,
    pub overrides_test: Option<Stat>,
    pub infeasible_test: Option<Stat>,
    pub exact_checks_test: Option<Stat>,
    pub min_vm_pu: f64,
    pub max_vm_pu: f64,
}

/// The rows of a `table3.json` or `ablations.json`.
pub fn read_rows(path: &Path) -> Result<Vec<Row>> {
    let text = fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    serde_json::from_str(&text).with_context(|| format!("parsing {}", path.display()))
}

/// `mean` alone for one run (or no spread), else `mean ± std`; `–` when absent. The format of
/// `sa2co reproduce`'s `table3.md`.
fn show(s: Option<Stat>, digits: usize) -> String {
    match s {
        None => "–".into(),
        Some(s) if s.n == 1 || s.std == 0.0 => format!("{:.*}", digits, s.mean),
        Some(s) => format!("{:.*} ± {:.*}", digits, s.mean, digits, s.std),
    }
}

/// A table in the form `sa2co reproduce` writes `table3.md` (and, with `exact_checks`,
/// `ablations.md`), byte for byte.
pub fn table_markdown(rows: &[Row], exact_checks: bool) -> String {
    let mut s = String::from(
        "| Algorithm | Runs | Training (min) | Decision p50 / p99 (µs) | Cost (£/day) | Improvement (%) | Unsafe executed, training | Unsafe proposals, training | Unsafe executed, test (h) | Overrides, test | Infeasible, test (h) |",
    );
    s += if exact_checks { " Exact checks, test |" } else { "" };
    s += " Voltage range (p.u.) |\n";
    s += &"|---".repeat(12 + usize::from(exact_checks));
    s += "|\n";
    for r in rows {
        let cells = [
            r.algorithm.clone(),
            runs(r),
            show(r.training_min, 1),
            format!("{} / {}", show(r.decision_us_p50, 1), show(r.decision_us_p99, 1)),
            show(r.cost_per_day, 2),
            show(r.improvement_pct, 2),
            show(r.unsafe_executed_training, 1),
            show(r.unsafe_proposals_training, 1),
            show(r.unsafe_executed_test, 1),
            show(r.overrides_test, 1),
            show(r.infeasible_test, 1),
        ];
        let _ = write!(s, "| {} |", cells.join(" | "));
        if exact_checks {
            let _ = write!(s, " {} |", show(r.exact_checks_test, 1));
        }
        let _ = writeln!(s, " {:.4} – {:.4} |", r.min_vm_pu, r.max_vm_pu);
    }
    s
}

fn runs(r: &Row) -> String {
    match r.episodes {
        Some(e) => format!("{} × {e} ep", r.runs),
        None => r.runs.to_string(),
    }
}

/// A decision time given in µs, in µs below a millisecond and in ms above.
fn time_us(s: Option<Stat>) -> String {
    match s {
        None => "–".into(),
        Some(s) if s.mean >= 1000.0 => format!("{:.1} ms", s.mean / 1000.0),
        Some(s) => format!("{:.1} µs", s.mean),
    }
}

/// The README's headline table: every row of ieee33's Table III (cost, saving and its share of
/// MPC's, unsafe hours in the test period, decision time and how many times faster than MPC's it
/// is, at the medians), and beside it the same algorithm's saving on the calibrated scenario
/// ieee33-paper. Read from `results/ieee33/table3.json` and `results/ieee33-paper/table3.json`
/// under `repo_root`.
pub fn headline(repo_root: &Path) -> Result<String> {
    let ieee33 = read_rows(&repo_root.join("results/ieee33/table3.json"))?;
    let paper = read_rows(&repo_root.join("results/ieee33-paper/table3.json"))?;
    let paper: BTreeMap<&str, &Row> = paper.iter().map(|r| (r.algorithm.as_str(), r)).collect();
    let mpc = ieee33.iter().find(|r| r.algorithm.starts_with("MPC"));
    let mean = |s: Option<Stat>| s.map(|s| s.mean);
    let mut s = String::from(
        "| ieee33, test period (140 days) | Runs | Cost (£/day) | Saving (%) | Share of MPC's saving (%) | Unsafe executed (h) | Decision p50 / p99 | MPC's p50 / this p50 | Saving on ieee33-paper (%) |\n|---|---|---|---|---|---|---|---|---|\n",
    );
    for r in &ieee33 {
        let share = match (mean(r.improvement_pct), mpc.and_then(|m| mean(m.improvement_pct))) {
            (Some(x), Some(m)) if m != 0.0 => format!("{:.0}", 100.0 * x / m),
            _ => "–".into(),
        };
        let faster = match (mean(r.decision_us_p50), mpc.and_then(|m| mean(m.decision_us_p50))) {
            (Some(x), Some(m)) if x > 0.0 => format!("{:.0}×", m / x),
            _ => "–".into(),
        };
        let on_paper = paper.get(r.algorithm.as_str()).map_or_else(|| "–".to_string(), |p| show(p.improvement_pct, 2));
        let decision = match (r.decision_us_p50, r.decision_us_p99) {
            (None, None) => "–".to_string(),
            (p50, p99) => format!("{} / {}", time_us(p50), time_us(p99)),
        };
        let _ = writeln!(
            s,
            "| {} | {} | {} | {} | {share} | {} | {decision} | {faster} | {on_paper} |",
            r.algorithm,
            runs(r),
            show(r.cost_per_day, 2),
            show(r.improvement_pct, 2),
            show(r.unsafe_executed_test, 1),
        );
    }
    Ok(s)
}

/// The learners of a per-seed table, in the order of Table III, with their display names.
const LEARNERS: [(&str, &str); 4] = [("sac", "SAC"), ("acpf-sac", "ACPF-SAC"), ("csac", "CSAC"), ("sa2co", "SA2CO")];

/// Per seed, over the test period, for every learner with reports in `DIR/eval/ALGO-sN.json`:
/// the saving, the unsafe executed and overridden hours, and from the run folder each report
/// names (`checkpoint`, relative to `repo_root`) the unsafe commands executed in training and
/// the training minutes (the sum of `metrics.csv`'s `wall_s`).
pub fn seeds(repo_root: &Path, dir: &str) -> Result<String> {
    let eval = repo_root.join(dir).join("eval");
    let mut table = Vec::new();
    let mut most = 0;
    for (algo, name) in LEARNERS {
        let mut reports = Vec::new();
        while let Ok(text) = fs::read_to_string(eval.join(format!("{algo}-s{}.json", reports.len()))) {
            let v: Value = serde_json::from_str(&text).with_context(|| format!("parsing {}/{algo}-s{}.json", eval.display(), reports.len()))?;
            reports.push(v);
        }
        if !reports.is_empty() {
            most = most.max(reports.len());
            table.push((name, reports));
        }
    }
    if table.is_empty() {
        bail!("no per-seed reports (ALGO-s0.json) in {}", eval.display());
    }
    let seeds: Vec<String> = (0..most).map(|n| n.to_string()).collect();
    let mut s = format!(
        "| test period, seed {} | saving (%) | unsafe executed, test (h) | overrides, test | unsafe executed, training | training (min) |\n|---|---|---|---|---|---|\n",
        seeds.join(" / ")
    );
    for (name, reports) in &table {
        let mut cols: [Vec<String>; 5] = Default::default();
        for r in reports {
            let num = |k: &str| r.get(k).and_then(Value::as_f64).ok_or_else(|| anyhow!("{name}: report without {k}"));
            cols[0].push(format!("{:.2}", num("improvement_pct")?));
            cols[1].push(format!("{}", num("unsafe_executed")?));
            cols[2].push(format!("{}", num("overrides")?));
            let run = r.get("checkpoint").and_then(Value::as_str).map(|c| repo_root.join(c).join("metrics.csv"));
            match run.as_deref().map(training) {
                Some(Ok((unsafe_executed, minutes))) => {
                    cols[3].push(unsafe_executed.to_string());
                    cols[4].push(format!("{minutes:.1}"));
                }
                Some(Err(e)) => return Err(e),
                None => {
                    cols[3].push("–".into());
                    cols[4].push("–".into());
                }
            }
        }
        let _ = writeln!(s, "| {name} | {} |", cols.map(|c| c.join(" / ")).join(" | "));
    }
    Ok(s)
}

/// Unsafe commands executed over a training run and its minutes, from its `metrics.csv`.
fn training(metrics: &Path) -> Result<(u64, f64)> {
    let text = fs::read_to_string(metrics).with_context(|| format!("reading {}", metrics.display()))?;
    let mut lines = text.lines();
    let head: Vec<&str> = lines.next().unwrap_or_default().split(',').collect();
    let col = |name: &str| head.iter().position(|h| *h == name).ok_or_else(|| anyhow!("{}: no column {name}", metrics.display()));
    let (u, w) = (col("unsafe_executed")?, col("wall_s")?);
    let (mut unsafe_executed, mut wall_s) = (0u64, 0.0f64);
    for (i, line) in lines.enumerate().filter(|(_, l)| !l.is_empty()) {
        let cells: Vec<&str> = line.split(',').collect();
        let cell = |c: usize| cells.get(c).copied().ok_or_else(|| anyhow!("{}: row {} is short", metrics.display(), i + 2));
        unsafe_executed += cell(u)?.parse::<u64>().with_context(|| format!("{}: row {}", metrics.display(), i + 2))?;
        wall_s += cell(w)?.parse::<f64>().with_context(|| format!("{}: row {}", metrics.display(), i + 2))?;
    }
    Ok((unsafe_executed, wall_s / 60.0))
}

/// The markdown a marker asks for: `spec` is what follows `report:` in the marker, such as
/// `headline` or `table3 results/ieee33`.
pub fn render(spec: &str, repo_root: &Path) -> Result<String> {
    let mut words = spec.split_whitespace();
    let kind = words.next().unwrap_or_default();
    let arg = words.next();
    if words.next().is_some() {
        bail!("report marker `{spec}`: one kind and at most one folder");
    }
    let dir = || arg.ok_or_else(|| anyhow!("report marker `{spec}`: `{kind}` needs a results folder, e.g. `{kind} results/ieee33`"));
    match kind {
        "headline" if arg.is_none() => headline(repo_root),
        "table3" => Ok(table_markdown(&read_rows(&repo_root.join(dir()?).join("table3.json"))?, false)),
        "ablations" => Ok(table_markdown(&read_rows(&repo_root.join(dir()?).join("ablations.json"))?, true)),
        "seeds" => seeds(repo_root, dir()?),
        _ => bail!("report marker `{spec}`: unknown kind (headline, table3 DIR, ablations DIR, seeds DIR)"),
    }
}

const OPEN: &str = "<!-- report:";
const CLOSE: &str = "<!-- /report -->";

/// `text` with every marked region replaced by what its marker renders. A marker line is
/// `<!-- report:SPEC -->` alone on its line, closed by `<!-- /report -->` alone on a later line;
/// everything outside the regions is kept byte for byte. `name` labels errors.
pub fn rewrite(text: &str, name: &str, repo_root: &Path) -> Result<String> {
    let mut out = String::with_capacity(text.len());
    let mut open: Option<usize> = None;
    for (i, line) in text.split_inclusive('\n').enumerate() {
        let t = line.trim();
        if let Some(spec) = t.strip_prefix(OPEN) {
            if let Some(at) = open {
                bail!("{name}:{}: a report marker inside the one opened at line {}", i + 1, at + 1);
            }
            let spec = spec.strip_suffix("-->").ok_or_else(|| anyhow!("{name}:{}: a report marker must end with `-->` on its line", i + 1))?;
            out += line;
            if !line.ends_with('\n') {
                out.push('\n');
            }
            out += &render(spec.trim(), repo_root).with_context(|| format!("{name}:{}", i + 1))?;
            open = Some(i);
        } else if t == CLOSE {
            if open.take().is_none() {
                bail!("{name}:{}: `{CLOSE}` without a report marker before it", i + 1);
            }
            out += line;
        } else if open.is_none() {
            out += line;
        }
    }
    if let Some(at) = open {
        bail!("{name}:{}: report marker never closed with `{CLOSE}`", at + 1);
    }
    Ok(out)
}

/// Renders the marked regions of `file` from the results under `repo_root`. Returns whether
/// they differ from what the file holds; with `write`, rewrites the file when they do.
pub fn update_markers(file: &Path, repo_root: &Path, write: bool) -> Result<bool> {
    let text = fs::read_to_string(file).with_context(|| format!("reading {}", file.display()))?;
    let new = rewrite(&text, &file.display().to_string(), repo_root)?;
    let stale = new != text;
    if stale && write {
        fs::write(file, new).with_context(|| format!("writing {}", file.display()))?;
    }
    Ok(stale)
}

/// The files that may hold report markers: `README.md` and every `.md` under `docs/src`.
pub fn marked_files(repo_root: &Path) -> Result<Vec<PathBuf>> {
    let mut files = vec![repo_root.join("README.md")];
    walk(&repo_root.join("docs/src"), &mut |p| {
        if p.extension().is_some_and(|e| e == "md") {
            files.push(p.to_path_buf());
        }
    })?;
    Ok(files)
}

/// [`update_markers`] on every one of [`marked_files`]; returns the files whose regions were
/// stale (and, with `write`, are now rewritten).
pub fn update_all(repo_root: &Path, write: bool) -> Result<Vec<PathBuf>> {
    let mut stale = Vec::new();
    for f in marked_files(repo_root)? {
        if update_markers(&f, repo_root, write)? {
            stale.push(f);
        }
    }
    Ok(stale)
}

/// `sa2co report`: rewrites every stale marked region under `repo_root` (with `check`, only
/// lists the stale files) and says which; returns the stale files, relative to the root.
pub fn report(repo_root: &Path, check: bool) -> Result<Vec<PathBuf>> {
    let stale: Vec<PathBuf> = update_all(repo_root, !check)?.into_iter().map(|f| f.strip_prefix(repo_root).map(Path::to_path_buf).unwrap_or(f)).collect();
    for f in &stale {
        println!("{} {}", if check { "stale:" } else { "rewrote" }, f.display());
    }
    if stale.is_empty() {
        println!("every marked region is up to date");
    }
    Ok(stale)
}

fn walk(dir: &Path, f: &mut dyn FnMut(&Path)) -> Result<()> {
    let mut entries: Vec<_> = fs::read_dir(dir).with_context(|| format!("listing {}", dir.display()))?.collect::<std::io::Result<_>>()?;
    entries.sort_by_key(|e| e.path());
    for e in entries {
        let p = e.path();
        if e.file_type()?.is_dir() {
            walk(&p, f)?;
        } else {
            f(&p);
        }
    }
    Ok(())
}

/// Whether a JSON string names a place on one machine: it starts with `/` or `~`, or holds
/// `/work/` or `/root/`.
pub fn is_absolute(s: &str) -> bool {
    s.starts_with('/') || s.starts_with('~') || s.contains("/work/") || s.contains("/root/")
}

/// Every JSON string value under `repo_root/results` that [`is_absolute`], with its file.
pub fn absolute_paths(repo_root: &Path) -> Result<Vec<(PathBuf, String)>> {
    fn strings(v: &Value, found: &mut Vec<String>) {
        match v {
            Value::String(s) if is_absolute(s) => found.push(s.clone()),
            Value::Array(a) => a.iter().for_each(|x| strings(x, found)),
            Value::Object(o) => o.values().for_each(|x| strings(x, found)),
            _ => {}
        }
    }
    let mut files = Vec::new();
    walk(&repo_root.join("results"), &mut |p| {
        if p.extension().is_some_and(|e| e == "json") {
            files.push(p.to_path_buf());
        }
    })?;
    let mut out = Vec::new();
    for f in files {
        let text = fs::read_to_string(&f).with_context(|| format!("reading {}", f.display()))?;
        let v: Value = serde_json::from_str(&text).with_context(|| format!("parsing {}", f.display()))?;
        let mut found = Vec::new();
        strings(&v, &mut found);
        out.extend(found.into_iter().map(|s| (f.clone(), s)));
    }
    Ok(out)
}
