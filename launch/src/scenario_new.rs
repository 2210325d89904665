//! `sa2co scenario new`: a scenario for any MATPOWER feeder (rules in `sa2co_sim::scenario_new`),
//! with its high-risk buses chosen by the guard's data rule.

use anyhow::{Context, Result};
use sa2co_sim::scenario_new::{Draft, Request};
use sa2co_sim::timeseries::GbSeries;
use sa2co_sim::Network;
use std::path::{Path, PathBuf};

#[derive(clap::Subcommand)]
pub enum ScenarioCmd {
    /// Write a scenario for a feeder: devices placed on its weakest buses and sized from its peak.
    New(NewArgs),
}

#[derive(clap::Args)]
pub struct NewArgs {
    /// MATPOWER case file (.m).
    #[arg(long)]
    network: PathBuf,
    /// Where to write the scenario (TOML).
    #[arg(long)]
    out: PathBuf,
    #[arg(long, default_value_t = 4)]
    ess: usize,
    #[arg(long, default_value_t = 3)]
    wt: usize,
    #[arg(long, default_value_t = 3)]
    pv: usize,
    /// Fewest branches between two devices.
    #[arg(long, default_value_t = 3)]
    min_distance: usize,
    /// Scale the loads by X instead of searching for the largest multiple of 0.05 that keeps the
    /// idle feeder inside the limits in every training hour.
    #[arg(long, value_name = "X")]
    load_scale: Option<f64>,
    /// GB hourly series the scenario reads.
    #[arg(long, default_value_os_t = sa2co_sim::data_dir().join("gb_2019_2020_hourly.csv"))]
    series: PathBuf,
}

/// How many buses the guard watches when the stress test breaks none: ieee33's 12 of 32.
const FALLBACK_RISK_SHARE: f64 = 12.0 / 32.0;

pub fn run(cmd: ScenarioCmd) -> Result<()> {
    let ScenarioCmd::New(a) = cmd;
    let net = Network::from_file(&a.network)?;
    let series = GbSeries::from_file(&a.series)?;
    let out_dir = a.out.parent().filter(|d| !d.as_os_str().is_empty()).unwrap_or(Path::new("."));
    std::fs::create_dir_all(out_dir).with_context(|| format!("creating {}", out_dir.display()))?;
    let rel = |p: &Path| -> Result<String> {
        let abs = std::fs::canonicalize(p).with_context(|| format!("resolving {}", p.display()))?;
        let dir = std::fs::canonicalize(out_dir)?;
        Ok(pathdiff::diff_paths(&abs, &dir).unwrap_or(abs).display().to_string())
    };
    let name = a.out.file_stem().map(|s| s.to_string_lossy().into_owned()).context("--out needs a file name")?;
    let req = Request {
        name,
        network_path: rel(&a.network)?,
        series_path: rel(&a.series)?,
        n_ess: a.ess,
        n_wt: a.wt,
        n_pv: a.pv,
        min_distance: a.min_distance,
        load_scale: a.load_scale,
    };
    let mut draft = Draft::design(req, &net, &series)?;
    let sc = draft.scenario(&net, &series)?;
    let stress = "the high-risk buses' stress test (every ESS at full charge, then full discharge, in every training hour)";
    let risk = sa2co_guard::risk::high_risk_buses(&sc).context(stress)?;
    let ids = |v: &[usize]| v.iter().map(|&i| net.buses[i].id.to_string()).collect::<Vec<_>>().join(", ");
    draft.guard_note = if risk.is_empty() {
        let k = ((net.n_bus() - 1) as f64 * FALLBACK_RISK_SHARE).round().max(1.0) as usize;
        draft.high_risk_count = Some(k);
        let sc = draft.scenario(&net, &series)?;
        let risk = sa2co_guard::risk::high_risk_buses(&sc)?;
        format!(
            "# Charging every ESS at full power breaks no limit in any training hour, so the guard watches the\n\
             # {k} buses that come closest (ieee33's share, 12 of 32): {}.\n",
            ids(&risk)
        )
    } else {
        format!(
            "# The guard watches every bus that charging every ESS at full power takes below V_min (or\n# discharging above V_max) in some training hour: {} buses, {}.\n",
            risk.len(),
            ids(&risk)
        )
    };
    let text = draft.toml();
    // Read back before writing: what lands on disk is a scenario sa2co accepts.
    draft.scenario(&net, &series)?;
    sa2co_store::atomic::write_bytes(&a.out, text.as_bytes()).with_context(|| format!("writing {}", a.out.display()))?;
    println!("wrote {} ({}, {} buses)", a.out.display(), net.name, net.n_bus());
    let dev = |v: &[sa2co_sim::scenario_new::Placed]| v.iter().map(|p| format!("{} ({} kW)", p.bus, p.kw)).collect::<Vec<_>>().join(", ");
    println!("  ESS at {}; {} kWh each", dev(&draft.ess), draft.ess[0].kwh);
    println!("  WT at {}", dev(&draft.wt));
    println!("  PV at {}", dev(&draft.pv));
    println!("  load_scale {:.2}: idle feeder {:.4} .. {:.4} p.u. over the training period", draft.load_scale, draft.idle_train_vm.0, draft.idle_train_vm.1);
    if draft.idle_train_unsafe_hours > 0 {
        println!("  the idle feeder is outside the limits in {} training hours at this load_scale", draft.idle_train_unsafe_hours);
    }
    // The list in full is in the file; on the terminal, its first buses.
    let note = draft.guard_note.replace("# ", "  ").replace("#\n", "\n");
    match note.char_indices().nth(600) {
        Some((cut, _)) => println!("{} … (all of them in {})", &note[..cut], a.out.display()),
        None => print!("{note}"),
    }
    if let Err(e) = net.require_radial() {
        println!("note: {e}; `sa2co opt` (DistFlow) needs a single-source radial feeder");
    }
    Ok(())
}
