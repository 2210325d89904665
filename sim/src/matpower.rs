//! MATPOWER `.m` case files (format version 2): `baseMVA`, `bus`, `gen`, `branch`.
//!
//! Distribution cases such as `case33bw` and `case118zh` store loads in kW/kVAr and impedances in
//! ohms and convert them in trailing MATLAB code. We do not run MATLAB, so the parser recognises
//! exactly those conversion statements, applies them, and records each one in
//! [`MatpowerCase::conversions`] so the caller can show what was done. Any other statement is
//! refused with its line number: a case is never half-understood.

use crate::error::{Result, SimError};

/// Columns of `mpc.bus` (MATPOWER `idx_bus`), 0-based.
pub mod bus_col {
    pub const BUS_I: usize = 0;
    pub const BUS_TYPE: usize = 1;
    pub const PD: usize = 2;
    pub const QD: usize = 3;
    pub const GS: usize = 4;
    pub const BS: usize = 5;
    pub const VM: usize = 7;
    pub const VA: usize = 8;
    pub const BASE_KV: usize = 9;
    pub const VMAX: usize = 11;
    pub const VMIN: usize = 12;
    pub const MIN_COLS: usize = 13;
}

/// Columns of `mpc.branch` (MATPOWER `idx_brch`), 0-based.
pub mod branch_col {
    pub const F_BUS: usize = 0;
    pub const T_BUS: usize = 1;
    pub const BR_R: usize = 2;
    pub const BR_X: usize = 3;
    pub const BR_B: usize = 4;
    pub const TAP: usize = 8;
    pub const SHIFT: usize = 9;
    pub const BR_STATUS: usize = 10;
    pub const MIN_COLS: usize = 11;
}

/// Columns of `mpc.gen` (MATPOWER `idx_gen`), 0-based.
pub mod gen_col {
    pub const GEN_BUS: usize = 0;
    pub const VG: usize = 5;
    pub const GEN_STATUS: usize = 7;
    pub const MIN_COLS: usize = 10;
}

/// A matrix row with the source line it came from, so later checks can point at it.
#[derive(Debug, Clone, PartialEq)]
pub struct Row {
    pub line: usize,
    pub values: Vec<f64>,
}

/// The case as written in the file, after the recognised unit conversions.
#[derive(Debug, Clone)]
pub struct MatpowerCase {
    /// Path or name used in error messages.
    pub file: String,
    pub name: String,
    pub base_mva: f64,
    pub bus: Vec<Row>,
    pub gen: Vec<Row>,
    pub branch: Vec<Row>,
    /// Human-readable notes of every unit conversion applied, in order.
    pub conversions: Vec<String>,
}

impl MatpowerCase {
    pub fn from_file(path: &std::path::Path) -> Result<Self> {
        let text = crate::error::read_file(path)?;
        Self::parse(&text, &path.display().to_string())
    }

    pub fn parse(text: &str, file: &str) -> Result<Self> {
        Parser { file, lines: text.lines().collect(), pos: 0 }.run()
    }
}

struct Parser<'a> {
    file: &'a str,
    lines: Vec<&'a str>,
    pos: usize,
}

/// A statement whose effect we understand, found after the matrices.
enum Stmt {
    Ignore,
    Vbase(usize),
    Sbase,
    BranchOhmsToPu,
    BusKwToMw,
}

impl<'a> Parser<'a> {
    fn err(&self, line: usize, msg: impl Into<String>) -> SimError {
        SimError::Case { file: self.file.to_owned(), line, msg: msg.into() }
    }

    fn run(mut self) -> Result<MatpowerCase> {
        let mut name = String::new();
        let mut base_mva = None;
        let mut version = None;
        let mut bus = None;
        let mut gen = None;
        let mut branch = None;
        let mut vbase_kv_bus: Option<(usize, usize)> = None; // (bus row index, line)
        let mut sbase_line = None;
        let mut pending: Vec<(usize, Stmt)> = Vec::new();

        while self.pos < self.lines.len() {
            let lineno = self.pos + 1;
            let mut code = strip_comment(self.lines[self.pos]).trim().to_owned();
            self.pos += 1;
            // MATLAB continues a statement onto the next line with `...`.
            while let Some(head) = code.strip_suffix("...") {
                let next = self.lines.get(self.pos).map(|l| strip_comment(l).trim()).unwrap_or("");
                code = format!("{head} {next}");
                self.pos += 1;
            }
            if code.is_empty() {
                continue;
            }
            if let Some(rest) = code.strip_prefix("function") {
                let rest = rest.trim();
                name = rest.rsplit('=').next().unwrap_or(rest).trim().to_owned();
                continue;
            }
            if let Some((lhs, rhs)) = code.split_once('=') {
                let lhs = lhs.trim();
                let rhs = rhs.trim();
                match lhs {
                    "mpc.version" => {
                        let v = rhs.trim_end_matches(';').trim().trim_matches('\'');
                        if v != "2" {
                            return Err(self.err(lineno, format!("MATPOWER case format version '{v}' is not supported (only version 2)")));
                        }
                        version = Some(lineno);
                        continue;
                    }
                    "mpc.baseMVA" => {
                        let v = rhs.trim_end_matches(';').trim();
                        let x: f64 = v.parse().map_err(|_| self.err(lineno, format!("baseMVA '{v}' is not a number")))?;
                        if !(x.is_finite() && x > 0.0) {
                            return Err(self.err(lineno, format!("baseMVA must be positive, got {x}")));
                        }
                        base_mva = Some(x);
                        continue;
                    }
                    _ => {}
                }
                if let Some(field) = lhs.strip_prefix("mpc.") {
                    if rhs.starts_with('[') || rhs.starts_with('{') {
                        let closing = if rhs.starts_with('[') { ']' } else { '}' };
                        let numeric = closing == ']';
                        let rows = self.matrix(lineno, &rhs[1..], closing, numeric)?;
                        match field {
                            "bus" => bus = Some(rows),
                            "gen" => gen = Some(rows),
                            "branch" => branch = Some(rows),
                            _ => {} // gencost, bus_name, ...: not needed for power flow
                        }
                        continue;
                    }
                }
            }
            // Anything else must be one of the known trailing statements.
            let stmt = classify(&code).ok_or_else(|| {
                self.err(lineno, format!("unsupported MATLAB statement '{code}': only the kW->MW and ohm->p.u. conversions of MATPOWER's distribution cases are understood"))
            })?;
            match stmt {
                Stmt::Vbase(row) => vbase_kv_bus = Some((row, lineno)),
                Stmt::Sbase => sbase_line = Some(lineno),
                Stmt::Ignore => {}
                s => pending.push((lineno, s)),
            }
        }

        let eof = self.lines.len().max(1);
        version.ok_or_else(|| self.err(eof, "missing mpc.version = '2'"))?;
        let base_mva = base_mva.ok_or_else(|| self.err(eof, "missing mpc.baseMVA"))?;
        let mut bus = bus.ok_or_else(|| self.err(eof, "missing mpc.bus matrix"))?;
        let gen = gen.ok_or_else(|| self.err(eof, "missing mpc.gen matrix"))?;
        let mut branch = branch.ok_or_else(|| self.err(eof, "missing mpc.branch matrix"))?;
        self.check_cols(&bus, bus_col::MIN_COLS, "bus")?;
        self.check_cols(&gen, gen_col::MIN_COLS, "gen")?;
        self.check_cols(&branch, branch_col::MIN_COLS, "branch")?;

        let mut conversions = Vec::new();
        for (line, stmt) in pending {
            match stmt {
                Stmt::BranchOhmsToPu => {
                    let (row, vline) = vbase_kv_bus.ok_or_else(|| self.err(line, "ohm->p.u. conversion uses Vbase, which is not defined before it"))?;
                    if sbase_line.is_none() {
                        return Err(self.err(line, "ohm->p.u. conversion uses Sbase, which is not defined before it"));
                    }
                    let kv =
                        bus.get(row).map(|r| r.values[bus_col::BASE_KV]).ok_or_else(|| self.err(vline, format!("Vbase refers to bus row {} which does not exist", row + 1)))?;
                    if !(kv.is_finite() && kv > 0.0) {
                        return Err(self.err(vline, format!("Vbase: baseKV of bus row {} is {kv}, not a positive voltage", row + 1)));
                    }
                    let zbase = kv * kv / base_mva;
                    for r in &mut branch {
                        r.values[branch_col::BR_R] /= zbase;
                        r.values[branch_col::BR_X] /= zbase;
                    }
                    conversions.push(format!("line {line}: branch r, x converted from ohms to p.u. with Zbase = ({kv} kV)^2 / {base_mva} MVA = {zbase:.6} ohm"));
                }
                Stmt::BusKwToMw => {
                    for r in &mut bus {
                        r.values[bus_col::PD] /= 1e3;
                        r.values[bus_col::QD] /= 1e3;
                    }
                    conversions.push(format!("line {line}: bus Pd, Qd converted from kW/kVAr to MW/MVAr (/1e3)"));
                }
                _ => unreachable!(),
            }
        }
        Ok(MatpowerCase { file: self.file.to_owned(), name, base_mva, bus, gen, branch, conversions })
    }

    fn check_cols(&self, rows: &[Row], min: usize, what: &str) -> Result<()> {
        if rows.is_empty() {
            let line = self.lines.len().max(1);
            return Err(self.err(line, format!("mpc.{what} has no rows")));
        }
        for r in rows {
            if r.values.len() < min {
                return Err(self.err(r.line, format!("mpc.{what} row has {} columns, at least {min} are required", r.values.len())));
            }
        }
        Ok(())
    }

    /// Reads matrix rows until the closing bracket. `first` is the text after the opening bracket.
    fn matrix(&mut self, start_line: usize, first: &str, closing: char, numeric: bool) -> Result<Vec<Row>> {
        let mut rows = Vec::new();
        let mut chunk = first.to_owned();
        let mut line = start_line;
        loop {
            let (body, done) = match chunk.find(closing) {
                Some(i) => (chunk[..i].to_owned(), true),
                None => (chunk.clone(), false),
            };
            if numeric {
                for piece in body.split(';') {
                    let toks: Vec<&str> = piece.split(|c: char| c.is_whitespace() || c == ',').filter(|s| !s.is_empty()).collect();
                    if toks.is_empty() {
                        continue;
                    }
                    let mut values = Vec::with_capacity(toks.len());
                    for t in toks {
                        let v: f64 = parse_number(t).ok_or_else(|| self.err(line, format!("'{t}' is not a number")))?;
                        if !v.is_finite() {
                            return Err(self.err(line, format!("'{t}' is not a finite number")));
                        }
                        values.push(v);
                    }
                    rows.push(Row { line, values });
                }
            }
            if done {
                return Ok(rows);
            }
            if self.pos >= self.lines.len() {
                return Err(self.err(start_line, format!("matrix opened here is never closed with '{closing}' (file truncated?)")));
            }
            line = self.pos + 1;
            chunk = strip_comment(self.lines[self.pos]).to_owned();
            self.pos += 1;
        }
    }
}

fn parse_number(t: &str) -> Option<f64> {
    match t {
        "Inf" | "inf" => Some(f64::INFINITY),
        "-Inf" | "-inf" => Some(f64::NEG_INFINITY),
        _ => t.parse().ok(),
    }
}

fn strip_comment(line: &str) -> &str {
    let mut in_str = false;
    for (i, c) in line.char_indices() {
        match c {
            '\'' => in_str = !in_str,
            '%' if !in_str => return &line[..i],
            _ => {}
        }
    }
    line
}

fn classify(code: &str) -> Option<Stmt> {
    let s: String = code.chars().filter(|c| !c.is_whitespace()).collect();
    let s = s.trim_end_matches(';');
    if s.starts_with('[') && (s.ends_with("=idx_bus") || s.ends_with("=idx_brch") || s.ends_with("=idx_gen") || s.ends_with("=idx_cost")) {
        return Some(Stmt::Ignore);
    }
    if let Some(rest) = s.strip_prefix("Vbase=mpc.bus(") {
        let (row, tail) = rest.split_once(",BASE_KV)")?;
        let row: usize = row.parse().ok()?;
        if tail == "*1e3" && row >= 1 {
            return Some(Stmt::Vbase(row - 1));
        }
        return None;
    }
    match s {
        "Sbase=mpc.baseMVA*1e6" => Some(Stmt::Sbase),
        "mpc.branch(:,[BR_RBR_X])=mpc.branch(:,[BR_RBR_X])/(Vbase^2/Sbase)" => Some(Stmt::BranchOhmsToPu),
        "mpc.bus(:,[PD,QD])=mpc.bus(:,[PD,QD])/1e3" | "mpc.bus(:,[PDQD])=mpc.bus(:,[PDQD])/1e3" => Some(Stmt::BusKwToMw),
        _ => None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const TINY: &str = "function mpc = tiny\nmpc.version = '2';\nmpc.baseMVA = 10;\nmpc.bus = [\n 1 3 0 0 0 0 1 1 0 12.66 1 1 1;\n 2 1 100 60 0 0 1 1 0 12.66 1 1.1 0.9;\n];\nmpc.gen = [\n 1 0 0 10 -10 1 100 1 10 0;\n];\nmpc.branch = [\n 1 2 0.0922 0.0470 0 0 0 0 0 0 1 -360 360;\n];\n";

    #[test]
    fn plain_case_keeps_units() {
        let c = MatpowerCase::parse(TINY, "tiny.m").unwrap();
        assert_eq!(c.bus.len(), 2);
        assert_eq!(c.bus[1].values[bus_col::PD], 100.0);
        assert!(c.conversions.is_empty());
    }

    #[test]
    fn conversions_are_applied_and_recorded() {
        let text = format!(
            "{TINY}Vbase = mpc.bus(1, BASE_KV) * 1e3;\nSbase = mpc.baseMVA * 1e6;\nmpc.branch(:, [BR_R BR_X]) = mpc.branch(:, [BR_R BR_X]) / (Vbase^2 / Sbase);\nmpc.bus(:, [PD, QD]) = mpc.bus(:, [PD, QD]) / 1e3;\n"
        );
        let c = MatpowerCase::parse(&text, "tiny.m").unwrap();
        assert_eq!(c.conversions.len(), 2);
        assert!((c.bus[1].values[bus_col::PD] - 0.1).abs() < 1e-15);
        let zbase = 12.66f64 * 12.66 / 10.0;
        assert!((c.branch[0].values[branch_col::BR_R] - 0.0922 / zbase).abs() < 1e-15);
    }

    #[test]
    fn unknown_statement_names_its_line() {
        let text = format!("{TINY}mpc.bus(:, PD) = mpc.bus(:, PD) * 2;\n");
        let e = MatpowerCase::parse(&text, "tiny.m").unwrap_err().to_string();
        assert!(e.contains("tiny.m:14"), "{e}");
        assert!(e.contains("unsupported MATLAB statement"), "{e}");
    }

    #[test]
    fn truncated_matrix_is_refused() {
        let text = &TINY[..TINY.find("];\nmpc.branch").unwrap() - 40];
        let e = MatpowerCase::parse(text, "cut.m").unwrap_err().to_string();
        assert!(e.contains("never closed") || e.contains("missing"), "{e}");
    }

    #[test]
    fn bad_number_names_line_and_token() {
        let text = TINY.replace("100 60", "1OO 60");
        let e = MatpowerCase::parse(&text, "bad.m").unwrap_err().to_string();
        assert!(e.contains("bad.m:6") && e.contains("'1OO'"), "{e}");
    }

    #[test]
    fn short_row_is_refused() {
        let text = TINY.replace(" 2 1 100 60 0 0 1 1 0 12.66 1 1.1 0.9;", " 2 1 100 60;");
        let e = MatpowerCase::parse(&text, "short.m").unwrap_err().to_string();
        assert!(e.contains("short.m:6") && e.contains("columns"), "{e}");
    }
}
