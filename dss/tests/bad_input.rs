//! Input outside the supported subset, or broken, is refused with an error
//! that names the file, the line and the element/property at fault.

use sa2co_dss::{Circuit, DssError, Feeder};

const ROOT: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../data/feeders/opendss/");

const SMALL: &str = "Clear
New Circuit.small basekv=4.16 bus1=src pu=1.0 R1=0 X1=0.0001 R0=0 X0=0.0001
New LineCode.lc3 nphases=3 units=kft
~ rmatrix=[0.0866 | 0.0295 0.0883 | 0.0290 0.0299 0.0874]
~ xmatrix=[0.2041 | 0.0950 0.1985 | 0.0728 0.0802 0.2017]
New Line.l1 phases=3 bus1=src bus2=b LineCode=lc3 length=1 units=kft
New Load.d1 bus1=b.1 phases=1 kv=2.4 kw=100 kvar=50
Set VoltageBases=[4.16]
CalcVoltageBases
Solve
";

/// Builds `SMALL` with one line replaced (or appended) and returns the error text.
fn error_of(text: &str) -> String {
    let dir = std::env::temp_dir();
    let r = Circuit::from_str(text, "case.dss", &dir).and_then(Feeder::new);
    match r {
        Ok(_) => panic!("accepted:\n{text}"),
        Err(e) => {
            assert!(matches!(e, DssError::Input { .. }), "not an input error: {e}");
            e.to_string()
        }
    }
}

fn with_line(n: usize, line: &str) -> String {
    let mut l: Vec<&str> = SMALL.lines().collect();
    l.insert(n, line);
    l.join("\n")
}

fn assert_names(err: &str, parts: &[&str]) {
    for p in parts {
        assert!(err.to_lowercase().contains(&p.to_lowercase()), "error '{err}' does not mention '{p}'");
    }
}

#[test]
fn the_small_case_itself_is_accepted() {
    let dir = std::env::temp_dir();
    let mut f = Feeder::new(Circuit::from_str(SMALL, "case.dss", &dir).unwrap()).unwrap();
    let s = f.solve().unwrap();
    assert_eq!(f.node_names().len(), 6);
    // the loaded phase sags, the others do not
    let v = |n: &str| s.voltages[f.node_names().iter().position(|x| x == n).unwrap()].norm() / 2401.777;
    assert!(v("b.1") < v("b.2") - 1e-3);
}

#[test]
fn truncated_files_are_refused() {
    let ieee13 = std::fs::read_to_string(format!("{ROOT}13Bus/IEEE13Nodeckt.dss")).unwrap();
    let dir = format!("{ROOT}13Bus");
    // cut inside an array: the bracket never closes
    let cut = ieee13.find("kVAs=[1666 1666]").unwrap() + "kVAs=[1666".len();
    let line = ieee13[..cut].lines().count();
    let e = Circuit::from_str(&ieee13[..cut], "IEEE13Nodeckt.dss", &dir).unwrap_err().to_string();
    assert_names(&e, &[&format!("IEEE13Nodeckt.dss:{line}:"), "Transformer.Reg1", "unbalanced ["]);
    // cut after `LineCode=`: a property without a value
    let cut = ieee13.find("LineCode=mtx601 Length=2000").unwrap() + "LineCode=".len();
    let line = ieee13[..cut].lines().count();
    let e = Circuit::from_str(&ieee13[..cut], "IEEE13Nodeckt.dss", &dir).unwrap_err().to_string();
    assert_names(&e, &[&format!("IEEE13Nodeckt.dss:{line}:"), "Line.650632", "LineCode has no value"]);
    // cut after `Bus1=...`: a line without its second bus
    let cut = ieee13.find("Bus2=632.1.2.3").unwrap();
    let line = ieee13[..cut].lines().count();
    let e = Feeder::new(Circuit::from_str(&ieee13[..cut], "IEEE13Nodeckt.dss", &dir).unwrap()).unwrap_err().to_string();
    assert_names(&e, &[&format!("IEEE13Nodeckt.dss:{line}:"), "Line.650632", "bus2"]);
    // cut before any circuit
    let e = Circuit::from_str("Clear\nSet DefaultBaseFrequency=60\n", "x.dss", &dir).unwrap_err().to_string();
    assert_names(&e, &["x.dss", "no circuit"]);
}

#[test]
fn unknown_elements_properties_and_commands_are_refused() {
    let e = error_of(&with_line(7, "New Fuse.f1 MonitoredObj=Line.l1"));
    assert_names(&e, &["case.dss:8:", "Fuse"]);
    let e = error_of(&with_line(7, "New Load.d2 bus1=b.2 kv=2.4 kw=10 zipv=[1 0 0 1 0 0 0.5]"));
    assert_names(&e, &["case.dss:8:", "Load.d2", "zipv", "unsupported"]);
    let e = error_of(&with_line(7, "New Load.d2 bus1=b.2 kv=2.4 kw=10 foo=3"));
    assert_names(&e, &["case.dss:8:", "Load.d2", "unknown property 'foo'"]);
    let e = error_of(&with_line(7, "New Load.d2 bus1=b.2 kv=2.4 kw=10 model=8"));
    assert_names(&e, &["case.dss:8:", "Load.d2", "model", "8"]);
    let e = error_of(&with_line(7, "Plot Profile"));
    assert_names(&e, &["case.dss:8:", "unknown command 'Plot'"]);
    let e = error_of(&with_line(7, "Set Algorithm=Newton"));
    assert_names(&e, &["case.dss:8:", "Algorithm"]);
    let e = error_of(&with_line(7, "Edit Line.nope length=2"));
    assert_names(&e, &["case.dss:8:", "Line.nope", "not defined"]);
    let e = error_of(&with_line(7, "New Line.l2 bus1=b bus2=c LineCode=missing"));
    assert_names(&e, &["case.dss:8:", "Line.l2", "LineCode", "missing"]);
    let e = error_of(&with_line(7, "New Line.l1 bus1=b bus2=c"));
    assert_names(&e, &["case.dss:8:", "Line.l1", "already defined"]);
}

#[test]
fn bad_bus_node_references_are_refused() {
    let e = error_of(&with_line(7, "New Load.d2 bus1=b.a phases=1 kv=2.4 kw=10"));
    assert_names(&e, &["case.dss:8:", "Load.d2", "bus1", "node 'a'"]);
    let e = error_of(&with_line(7, "New Load.d2 bus1=b.1.2.3 phases=1 kv=2.4 kw=10"));
    assert_names(&e, &["case.dss:8:", "Load.d2", "3 nodes for 2 conductors"]);
    let e = error_of(&with_line(7, "New Line.l2 phases=3 bus1=b.1.1.2 bus2=c LineCode=lc3"));
    assert_names(&e, &["case.dss:8:", "Line.l2", "node 1 is connected to two conductors"]);
    let e = error_of(&with_line(7, "New Line.l2 phases=3 bus1=.1.2.3 bus2=c LineCode=lc3"));
    assert_names(&e, &["case.dss:8:", "Line.l2", "bus1", "no name"]);
}

#[test]
fn inconsistent_matrices_are_refused() {
    let e = error_of(&with_line(7, "New LineCode.bad nphases=3 rmatrix=[1 | 2 3]"));
    assert_names(&e, &["case.dss:8:", "LineCode.bad", "rmatrix", "does not fit 3 phases"]);
    let e = error_of(&with_line(7, "New LineCode.bad nphases=2 xmatrix=[1 2 | 3 4]"));
    assert_names(&e, &["case.dss:8:", "LineCode.bad", "xmatrix", "not symmetric"]);
    let e = error_of(&with_line(7, "New LineCode.bad nphases=2 cmatrix=[1 | x 3]"));
    assert_names(&e, &["case.dss:8:", "LineCode.bad", "cmatrix", "'x'"]);
    let e = error_of(&with_line(7, "New Line.l2 bus1=b bus2=c LineCode=lc3 phases=2"));
    assert_names(&e, &["case.dss:8:", "Line.l2", "phases", "contradicts"]);
    let e = error_of(&with_line(7, "New LineCode.zero nphases=2 rmatrix=[0 | 0 0] xmatrix=[0 | 0 0]\nNew Line.l2 bus1=b.1.2 bus2=c.1.2 LineCode=zero"));
    assert_names(&e, &["case.dss:9:", "Line.l2", "singular"]);
    let e = error_of(&with_line(7, "New Transformer.t1 windings=2 buses=[b c d]"));
    assert_names(&e, &["case.dss:8:", "Transformer.t1", "buses", "3 values for 2 windings"]);
}
