//! Each kind of bad case, scenario and data file is refused with a message that names it.

use sa2co_sim::{data_dir, Network, Scenario};
use std::path::Path;

fn base_toml() -> String {
    let text = std::fs::read_to_string(data_dir().join("../scenarios/ieee33.toml")).unwrap();
    let d = data_dir();
    text.replace("../data/networks/case33bw.m", &d.join("networks/case33bw.m").display().to_string())
        .replace("../data/gb_2019_2020_hourly.csv", &d.join("gb_2019_2020_hourly.csv").display().to_string())
}

fn load_err(toml: &str) -> String {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("bad.toml");
    std::fs::write(&p, toml).unwrap();
    let e = Scenario::load(&p).unwrap_err().to_string();
    assert!(e.contains("bad.toml"), "error must name the file: {e}");
    e
}

#[test]
fn the_base_scenario_loads() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("ok.toml");
    std::fs::write(&p, base_toml()).unwrap();
    let sc = Scenario::load(&p).unwrap();
    assert_eq!(sc.ess.len(), 4);
    assert_eq!((sc.wt.len(), sc.pv.len()), (3, 3));
}

#[test]
fn unknown_bus_is_named() {
    let e = load_err(&base_toml().replace("bus = 31", "bus = 34"));
    assert!(e.contains("ESS4") && e.contains("bus 34"), "{e}");
}

#[test]
fn slack_bus_device_is_refused() {
    let e = load_err(&base_toml().replace("bus = 21", "bus = 1"));
    assert!(e.contains("WT1") && e.contains("slack"), "{e}");
}

#[test]
fn negative_rating_is_named() {
    let e = load_err(&base_toml().replace("rating_kw = 400", "rating_kw = -400"));
    assert!(e.contains("WT2") && e.contains("rating_kw"), "{e}");
    let e = load_err(&base_toml().replace("p_max_kw = 150", "p_max_kw = -150"));
    assert!(e.contains("ESS1") && e.contains("power rating"), "{e}");
}

#[test]
fn soe_limits_out_of_order_are_named() {
    let e = load_err(&base_toml().replace("soe_min = 0.1", "soe_min = 0.95"));
    assert!(e.contains("SoE limits") && e.contains("soe_min=0.95"), "{e}");
}

#[test]
fn voltage_limits_out_of_order_are_named() {
    let e = load_err(&base_toml().replace("vmin_pu = 0.95", "vmin_pu = 1.1"));
    assert!(e.contains("vmin_pu"), "{e}");
}

#[test]
fn misspelt_field_and_bad_date_are_named() {
    let e = load_err(&base_toml().replace("e_kwh = 600", "e_kwhh = 600"));
    assert!(e.contains("e_kwhh"), "{e}");
    let e = load_err(&base_toml().replace("\"2019-10-10\"", "\"2019-10-32\""));
    assert!(e.contains("periods.train.end"), "{e}");
}

#[test]
fn a_period_the_data_cannot_cover_is_refused_at_load() {
    let e = load_err(&base_toml().replace("\"2020-08-30\"", "\"2020-10-30\""));
    assert!(e.contains("past the end"), "{e}");
    // 2020-03-29 has two missing prices (the spring clock change).
    let e = load_err(&base_toml().replace("\"2020-04-13\"", "\"2020-03-20\""));
    assert!(e.contains("price is empty") && e.contains("line 5044"), "{e}");
}

fn case_err(text: &str) -> String {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("broken.m");
    std::fs::write(&p, text).unwrap();
    let e = Network::from_file(Path::new(&p)).unwrap_err().to_string();
    assert!(e.contains("broken.m"), "error must name the file: {e}");
    e
}

fn case33() -> String {
    std::fs::read_to_string(data_dir().join("networks/case33bw.m")).unwrap()
}

#[test]
fn bad_cases_are_refused_with_the_line() {
    let good = case33();
    // Truncated in the middle of the branch matrix.
    let cut = &good[..good.find("\t12\t13\t").unwrap()];
    assert!(case_err(cut).contains("never closed"));
    // A branch to a bus that does not exist.
    let e = case_err(&good.replace("\t32\t33\t0.3410", "\t32\t34\t0.3410"));
    assert!(e.contains("unknown bus 34"), "{e}");
    // A generator at a bus that does not exist, named with its line.
    let gen_line = good.lines().position(|l| l.starts_with("mpc.gen = [")).unwrap() + 2;
    let e = case_err(&good.replace("mpc.gen = [\n\t1\t", "mpc.gen = [\n\t99\t"));
    assert!(e.contains(&format!("broken.m:{gen_line}")) && e.contains("generator at unknown bus 99"), "{e}");
    // A duplicated bus number.
    let e = case_err(&good.replace("\t3\t1\t90\t40", "\t2\t1\t90\t40"));
    assert!(e.contains("appears twice"), "{e}");
    // An island: open a branch of the tree.
    let e = case_err(&good.replace("\t17\t18\t0.7320\t0.5740\t0\t0\t0\t0\t0\t0\t1", "\t17\t18\t0.7320\t0.5740\t0\t0\t0\t0\t0\t0\t0"));
    assert!(e.contains("bus 18 is not connected"), "{e}");
    // Missing baseMVA.
    let e = case_err(&good.replace("mpc.baseMVA = 10;", ""));
    assert!(e.contains("baseMVA"), "{e}");
    // A zero impedance, with its line; a negative r (a star-equivalent leg) is read as MATPOWER does.
    let line = good.lines().position(|l| l.starts_with("\t17\t18\t")).unwrap() + 1;
    let e = case_err(&good.replace("\t17\t18\t0.7320\t0.5740", "\t17\t18\t0\t0"));
    assert!(e.contains(&format!("broken.m:{line}")) && e.contains("|z| > 0"), "{e}");
    let neg = good.replace("\t17\t18\t0.7320\t0.5740", "\t17\t18\t-0.0001\t0.5740");
    assert!(Network::from_case(&sa2co_sim::matpower::MatpowerCase::parse(&neg, "neg.m").unwrap()).is_ok());
    // NaN where MATPOWER leaves a column unused is read; in a column the power flow uses it is refused.
    let e = case_err(&good.replace("\t17\t18\t0.7320\t0.5740", "\t17\t18\tNaN\t0.5740"));
    assert!(e.contains("broken.m:") && e.contains("NaN"), "{e}");
    let pp = std::fs::read_to_string(data_dir().join("networks/pandapower/trafo3w.m")).unwrap();
    assert!(pp.contains("\tNaN\t"), "the export writes NaN in MBASE");
    let first = pp.lines().position(|l| l.starts_with("mpc.branch = [")).unwrap() + 1;
    let mut lines: Vec<String> = pp.lines().map(str::to_owned).collect();
    let mut f: Vec<&str> = lines[first].split('\t').collect();
    f[2] = "NaN";
    lines[first] = f.join("\t");
    let e = case_err(&lines.join("\n"));
    assert!(e.contains(&format!("broken.m:{}", first + 1)) && e.contains("BR_R is NaN"), "{e}");
}

#[test]
fn bad_series_files_are_refused_with_the_row() {
    let csv = std::fs::read_to_string(data_dir().join("gb_2019_2020_hourly.csv")).unwrap();
    let write = |text: &str| {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("series.csv");
        std::fs::write(&p, text).unwrap();
        sa2co_sim::timeseries::GbSeries::from_file(&p).map(|_| ()).unwrap_err().to_string()
    };
    let lines: Vec<&str> = csv.lines().collect();
    let mut dup = lines.clone();
    dup.insert(100, lines[99]);
    let e = write(&dup.join("\n"));
    assert!(e.contains("series.csv") && e.contains("line 101") && e.contains("duplicate"), "{e}");
    let mut gap = lines.clone();
    gap.remove(200);
    let e = write(&gap.join("\n"));
    assert!(e.contains("line 201") && e.contains("gap"), "{e}");
    let e = write(&csv.replacen("24.56", "nan", 1));
    assert!(e.contains("line 2") && e.contains("price"), "{e}");
}

#[test]
fn the_validation_period_is_held_out_of_training_and_test() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("ok.toml");
    std::fs::write(&p, base_toml()).unwrap();
    let sc = Scenario::load(&p).unwrap();
    // 2019-09-01 .. 2019-09-20: twenty whole days, ending the day before training starts.
    let v = sc.period(sa2co_sim::PeriodName::Validation).unwrap();
    assert_eq!(v.hours(), 20 * 24);
    assert_eq!(v.last.succ_opt().unwrap(), sc.train.first);
    let e = load_err(&base_toml().replace("start = \"2019-09-01\"\nend = \"2019-09-20\"", "start = \"2019-09-01\"\nend = \"2019-09-21\""));
    assert!(e.contains("periods.validation") && e.contains("overlaps periods.train"), "{e}");
    let e = load_err(&base_toml().replace("start = \"2019-09-01\"\nend = \"2019-09-20\"", "start = \"2020-08-30\"\nend = \"2020-08-31\""));
    assert!(e.contains("overlaps periods.test"), "{e}");
    // Without one, asking for it is an error that says what is missing.
    let i = base_toml().find("[periods.validation]").unwrap();
    let mut without = base_toml();
    without.replace_range(i..i + "[periods.validation]\nstart = \"2019-09-01\"\nend = \"2019-09-20\"\n".len(), "");
    std::fs::write(&p, without).unwrap();
    let e = Scenario::load(&p).unwrap().period(sa2co_sim::PeriodName::Validation).unwrap_err().to_string();
    assert!(e.contains("ok.toml") && e.contains("no [periods.validation]"), "{e}");
}
