//! The teacher the actor imitates is the MPC that `sa2co eval --algo mpc` scores.

use sa2co_agent::action_to_power;
use sa2co_agent::policy::Precision;
use sa2co_agent::train::SacConfig;
use sa2co_core::guard::GuardFlags;
use sa2co_core::Mode;
use sa2co_learn::sac::Sac;
use sa2co_learn::teacher::{imitate, rollout, LabelStore, TeacherConfig};
use sa2co_sim::{Env, PeriodName, Scenario};
use sa2co_study::eval::{evaluate, EvalArgs, Row};
use std::path::Path;

/// Ieee33 with a two-day training period (the series from `csv`), for short teaching runs.
fn short_scenario(csv: &Path) -> Scenario {
    let data = sa2co_sim::data_dir();
    let text = std::fs::read_to_string(data.join("../scenarios/ieee33.toml")).unwrap();
    let t = text
        .replace("network = \"../data/networks/case33bw.m\"", &format!("network = {:?}", data.join("networks/case33bw.m").display().to_string()))
        .replace("series = \"../data/gb_2019_2020_hourly.csv\"", &format!("series = {:?}", csv.display().to_string()))
        .replace("start = \"2019-09-21\"\nend = \"2019-10-10\"", "start = \"2019-09-21\"\nend = \"2019-09-22\"");
    assert_ne!(t, text);
    Scenario::parse(&t, "short.toml", |n, s| Ok((sa2co_sim::Network::from_file(n)?, sa2co_sim::timeseries::GbSeries::from_file(s)?))).unwrap()
}

fn small_sac(sc: &Scenario) -> SacConfig {
    let layout = Env::new(sc, PeriodName::Train).unwrap().layout();
    SacConfig { hidden: 32, relative_prices: Some(layout.prices().start), ..SacConfig::default() }
}

/// The policy folder's files, written to `out`, by name.
fn policy_files(sac: &Sac, out: &Path) -> Vec<(std::ffi::OsString, Vec<u8>)> {
    sac.save_policy(out).unwrap();
    let mut files: Vec<_> = std::fs::read_dir(out).unwrap().map(|e| e.unwrap().path()).collect();
    files.sort();
    files.iter().map(|f| (f.file_name().unwrap().to_owned(), std::fs::read(f).unwrap())).collect()
}

/// Over the training period of ieee33, the teacher's label in each state of its own rollout is,
/// mapped back to MW, the command MPC's row executes in that hour, for every hour up to the first
/// one the guard changed (the rollout is guarded, the MPC row is not); the guard leaves most of
/// the period to MPC, so the comparison covers most of it.
#[test]
fn the_teachers_labels_are_mpcs_commands() {
    let file = sa2co_sim::data_dir().join("../scenarios/ieee33.toml");
    let sc = Scenario::load(&file).unwrap();
    let args = EvalArgs {
        scenario: file.clone(),
        stress: Default::default(),
        algo: Row::Mpc,
        run_folder: None,
        period: PeriodName::Train,
        guard: GuardFlags { guard_mode: Mode::Unguarded, ..GuardFlags::default() },
        actor: Precision::F32,
        json: None,
        trace: None,
    };
    let (_, trace) = evaluate(&args, &sc).unwrap();
    let labels = rollout(&sc, None).unwrap();
    assert_eq!(labels.unlabelled, 0);
    assert_eq!(labels.obs.len(), trace.len());
    let layout = Env::new(&sc, PeriodName::Train).unwrap().layout();
    let soe = |o: &[f64]| o[layout.soe()].to_vec();
    let mut same = 0;
    for (i, ((obs, a), row)) in labels.obs.iter().zip(&labels.action).zip(&trace).enumerate() {
        // The rollout left MPC's trajectory where the guard changed a command.
        if i > 0 && soe(obs) != trace[i - 1].soe {
            break;
        }
        let (lo, hi) = (&obs[layout.p_min()], &obs[layout.p_max()]);
        let p: Vec<f64> = a.iter().enumerate().map(|(k, &x)| action_to_power(x, lo[k], hi[k])).collect();
        for (x, y) in p.iter().zip(&row.p_ess_mw) {
            assert!((x - y).abs() < 1e-9, "hour {}: label {p:?} MW, MPC executed {:?} MW", row.hour, row.p_ess_mw);
        }
        same += 1;
    }
    assert!(same >= trace.len() / 2, "the two trajectories agree for {same} of {} hours", trace.len());
}

/// Nothing from the test period or after it enters teaching: with every value of the series from
/// the first test hour on changed (prices, loads, wind and solar), a short teaching run (two
/// training days, two situations, one DAgger round) gives the same actor, bit for bit.
#[test]
fn the_test_period_does_not_enter_teaching() {
    let data = sa2co_sim::data_dir();
    let original = std::fs::read_to_string(data.join("gb_2019_2020_hourly.csv")).unwrap();
    let test_start = "2020-04-13T00:00:00Z";
    let mut changed = String::new();
    let mut rows_changed = 0;
    for (i, line) in original.lines().enumerate() {
        let cells: Vec<&str> = line.split(',').collect();
        if i == 0 || cells[0] < test_start {
            changed.push_str(line);
        } else {
            let scale = [1.3, 0.7, 0.5, 0.9];
            let out: Vec<String> = cells[1..].iter().zip(scale).map(|(c, k)| c.parse::<f64>().map_or(c.to_string(), |v| format!("{:.2}", v * k + 1.0))).collect();
            changed.push_str(&format!("{},{}", cells[0], out.join(",")));
            rows_changed += 1;
        }
        changed.push('\n');
    }
    assert!(rows_changed > 3360, "the test period and the days after it: {rows_changed} rows");
    let dir = tempfile::tempdir().unwrap();
    let series = dir.path().join("changed.csv");
    std::fs::write(&series, changed).unwrap();
    let cfg = TeacherConfig { rounds: 1, situations: 2, epochs: 3, threads: 1, ..TeacherConfig::default() };
    let policy = |sc: &Scenario, out: &Path| {
        let (sac, rounds) = imitate(sc, small_sac(sc), &cfg, 3, None, |_| {}).unwrap();
        assert_eq!(rounds.iter().map(|r| r.labels + r.unlabelled).sum::<usize>(), 2 * 2 * 48, "two rounds of two 48-hour situations");
        policy_files(&sac, out)
    };
    let a = policy(&short_scenario(&data.join("gb_2019_2020_hourly.csv")), &dir.path().join("a"));
    let b = policy(&short_scenario(&series), &dir.path().join("b"));
    assert!(!a.is_empty());
    assert!(a == b, "the taught actor changed with the test period's data");
    // The changed series is used: the same run on the test period sees other values.
    let (orig, chg) = (short_scenario(&data.join("gb_2019_2020_hourly.csv")), short_scenario(&series));
    assert_ne!(orig.profile(PeriodName::Test).unwrap().price, chg.profile(PeriodName::Test).unwrap().price);
}

/// A run stopped after its first round's labels were stored resumes from them: it labels only
/// the rounds after, and gives the actor of a run never stopped, bit for bit, reporting the
/// labelling time of the round it read. A store of another run is refused.
#[test]
fn a_resumed_teaching_run_gives_the_uninterrupted_actor() {
    let sc = short_scenario(&sa2co_sim::data_dir().join("gb_2019_2020_hourly.csv"));
    let cfg = TeacherConfig { rounds: 2, situations: 2, epochs: 3, threads: 2, ..TeacherConfig::default() };
    let dir = tempfile::tempdir().unwrap();
    let whole = LabelStore::open(&dir.path().join("whole")).unwrap();
    let (sac, rounds) = imitate(&sc, small_sac(&sc), &cfg, 5, Some(&whole), |_| {}).unwrap();
    assert_eq!(whole.rounds(), 3);
    assert!(rounds.iter().all(|r| !r.stored));
    let first_label_s = rounds[0].label_s;
    let uninterrupted = policy_files(&sac, &dir.path().join("a"));

    // Stopped in round 1: round 0's file is there, and a temporary of a writer killed half-way.
    let resumed = dir.path().join("resumed");
    std::fs::create_dir_all(&resumed).unwrap();
    std::fs::copy(dir.path().join("whole/round-00.safetensors"), resumed.join("round-00.safetensors")).unwrap();
    std::fs::write(resumed.join(".tmp-999999999-round-01.safetensors"), b"half").unwrap();
    let store = LabelStore::open(&resumed).unwrap();
    assert_eq!(store.rounds(), 1);
    assert!(!resumed.join(".tmp-999999999-round-01.safetensors").exists(), "the killed writer's temporary is removed");
    let (sac, rounds) = imitate(&sc, small_sac(&sc), &cfg, 5, Some(&store), |_| {}).unwrap();
    assert_eq!(rounds.iter().map(|r| r.stored).collect::<Vec<_>>(), [true, false, false]);
    assert_eq!(rounds[0].label_s.to_bits(), first_label_s.to_bits(), "a round read back reports the time its labelling took");
    assert!(policy_files(&sac, &dir.path().join("b")) == uninterrupted, "the resumed run's actor differs from the uninterrupted one's");
    assert_eq!(store.rounds(), 3, "the rounds it labelled are kept too");

    // Three situations a round are not this store's two.
    let other = TeacherConfig { situations: 3, ..cfg };
    let err = imitate(&sc, small_sac(&sc), &other, 5, Some(&store), |_| {}).err().expect("refused");
    assert!(err.to_string().contains("not of this run"), "{err}");
}
