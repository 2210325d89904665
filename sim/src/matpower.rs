//! MATPOWER `.m` case files (format version 2), evaluated as MATPOWER evaluates them.
//!
//! Distribution cases store loads in kW and impedances in ohms and convert them in trailing MATLAB
//! code (`case141` even derives reactive loads from a power factor). We do not run MATLAB; we
//! evaluate the small subset those files use: matrix literals, scalar variables, arithmetic and the
//! elementary functions, MATPOWER's named column indices (`idx_bus`, `idx_brch`, `idx_gen`,
//! `idx_cost`), and reading or assigning columns of `mpc.bus`, `mpc.branch` and `mpc.gen`. Every
//! statement that changes one of those matrices is recorded in [`MatpowerCase::conversions`].
//! Anything else is refused with its line: a case is never half-understood.

use crate::error::{Result, SimError};
use std::collections::HashMap;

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
    pub const PG: usize = 1;
    pub const QG: usize = 2;
    pub const QMAX: usize = 3;
    pub const QMIN: usize = 4;
    pub const VG: usize = 5;
    pub const GEN_STATUS: usize = 7;
    pub const MIN_COLS: usize = 10;
}

/// The outputs of MATPOWER's index functions in their output order (`[PQ, PV, ...] = idx_bus`
/// assigns them by position): in `idx_bus` the bus-type codes, then 1-based columns.
fn idx_values(func: &str) -> Option<Vec<f64>> {
    match func {
        "idx_bus" => Some([1.0, 2.0, 3.0, 4.0].into_iter().chain((1..=17).map(f64::from)).collect()),
        "idx_brch" => Some((1..=21).map(f64::from).collect()),
        "idx_gen" => Some([1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 22, 23, 24, 25, 11, 12, 13, 14, 15, 16, 17, 18, 19, 20, 21].into_iter().map(f64::from).collect()),
        "idx_cost" => Some([1.0, 2.0, 1.0, 2.0, 3.0, 4.0, 5.0].into()),
        _ => None,
    }
}

/// A matrix row with the source line it came from, so later checks can point at it.
#[derive(Debug, Clone, PartialEq)]
pub struct Row {
    pub line: usize,
    pub values: Vec<f64>,
}

/// The case after its MATLAB statements have run.
#[derive(Debug, Clone)]
pub struct MatpowerCase {
    /// Path or name used in error messages.
    pub file: String,
    pub name: String,
    pub base_mva: f64,
    pub bus: Vec<Row>,
    pub gen: Vec<Row>,
    pub branch: Vec<Row>,
    /// Every statement that changed `bus`, `branch` or `gen` after its literal, with its line.
    pub conversions: Vec<String>,
}

impl MatpowerCase {
    pub fn from_file(path: &std::path::Path) -> Result<Self> {
        let text = crate::error::read_file(path)?;
        Self::parse(&text, &path.display().to_string())
    }

    pub fn parse(text: &str, file: &str) -> Result<Self> {
        Eval { file, lines: text.lines().collect(), pos: 0, vars: HashMap::new(), mats: HashMap::new(), base_mva: None, version: None, conversions: Vec::new() }.run()
    }
}

/// A MATLAB value of the subset: a scalar, a real matrix, or a string (only `mpc.version`).
#[derive(Debug, Clone, PartialEq)]
enum Value {
    Num(f64),
    Mat { rows: usize, cols: usize, data: Vec<f64> },
    Str(String),
}

impl Value {
    fn shape(&self) -> (usize, usize) {
        match self {
            Value::Num(_) => (1, 1),
            Value::Mat { rows, cols, .. } => (*rows, *cols),
            Value::Str(_) => (1, 1),
        }
    }
}

struct Eval<'a> {
    file: &'a str,
    lines: Vec<&'a str>,
    pos: usize,
    vars: HashMap<String, f64>,
    /// Numeric fields of `mpc` given as matrix literals (bus, gen, branch, gencost, ...).
    mats: HashMap<String, Vec<Row>>,
    base_mva: Option<f64>,
    version: Option<String>,
    conversions: Vec<String>,
}

impl<'a> Eval<'a> {
    fn err(&self, line: usize, msg: impl Into<String>) -> SimError {
        SimError::Case { file: self.file.to_owned(), line, msg: msg.into() }
    }

    fn run(mut self) -> Result<MatpowerCase> {
        let mut name = String::new();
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
            if let Some(rest) = code.strip_prefix("function ") {
                name = rest.rsplit('=').next().unwrap_or(rest).trim().to_owned();
                continue;
            }
            // A matrix or cell literal spanning lines: `mpc.bus = [` ... `];`.
            if let Some((field, rhs)) = literal_start(&code) {
                let closing = if rhs.starts_with('[') { ']' } else { '}' };
                let rows = self.matrix(lineno, &rhs[1..], closing)?;
                if closing == ']' {
                    self.mats.insert(field.to_owned(), rows);
                }
                continue;
            }
            for stmt in split_statements(&code) {
                self.statement(lineno, stmt)?;
            }
        }

        let eof = self.lines.len().max(1);
        match self.version.as_deref() {
            Some("2") => {}
            Some(v) => return Err(self.err(eof, format!("MATPOWER case format version '{v}' is not supported (only version 2)"))),
            None => return Err(self.err(eof, "missing mpc.version = '2'")),
        }
        let base_mva = self.base_mva.ok_or_else(|| self.err(eof, "missing mpc.baseMVA"))?;
        let mut take = |what: &str, min: usize| -> Result<Vec<Row>> {
            let rows = self.mats.remove(what).ok_or_else(|| self.err(eof, format!("missing mpc.{what} matrix")))?;
            if rows.is_empty() {
                return Err(self.err(eof, format!("mpc.{what} has no rows")));
            }
            if let Some(r) = rows.iter().find(|r| r.values.len() < min) {
                return Err(self.err(r.line, format!("mpc.{what} row has {} columns, at least {min} are required", r.values.len())));
            }
            Ok(rows)
        };
        let bus = take("bus", bus_col::MIN_COLS)?;
        let gen = take("gen", gen_col::MIN_COLS)?;
        let branch = take("branch", branch_col::MIN_COLS)?;
        Ok(MatpowerCase { file: self.file.to_owned(), name, base_mva, bus, gen, branch, conversions: self.conversions })
    }

    fn statement(&mut self, line: usize, code: &str) -> Result<()> {
        let file = self.file;
        let unsupported = |why: &str| SimError::Case { file: file.to_owned(), line, msg: format!("unsupported MATLAB statement '{code}': {why}") };
        let toks = lex(code).map_err(|e| unsupported(&e))?;
        let Some(eq) = toks.iter().position(|t| t.tok == Tok::Op("=")) else {
            return Err(unsupported("only assignments are evaluated"));
        };
        let (lhs, rhs) = (&toks[..eq], &toks[eq + 1..]);
        // `[PQ, PV, ...] = idx_bus;`
        if lhs.first().map(|t| &t.tok) == Some(&Tok::Op("[")) && lhs.len() >= 2 {
            let func = match rhs {
                [Token { tok: Tok::Ident(f), .. }] => f.as_str(),
                _ => return Err(unsupported("a multiple assignment must call idx_bus, idx_brch, idx_gen or idx_cost")),
            };
            let values = idx_values(func).ok_or_else(|| unsupported(&format!("'{func}' is not one of MATPOWER's index functions")))?;
            let names: Vec<&str> = lhs[1..lhs.len() - 1].iter().filter_map(|t| if let Tok::Ident(n) = &t.tok { Some(n.as_str()) } else { None }).collect();
            if lhs.last().map(|t| &t.tok) != Some(&Tok::Op("]")) || names.len() > values.len() {
                return Err(unsupported(&format!("{func} has {} outputs", values.len())));
            }
            for (n, v) in names.iter().zip(values) {
                self.vars.insert((*n).to_owned(), v);
            }
            return Ok(());
        }
        let value = Parser { toks: rhs, pos: 0, ev: self, depth: 0 }.whole().map_err(|e| unsupported(&e))?;
        match lhs {
            [Token { tok: Tok::Ident(v), .. }] if v != "mpc" => {
                let Value::Num(x) = value else { return Err(unsupported("only scalar variables are supported")) };
                self.vars.insert(v.clone(), x);
            }
            [Token { tok: Tok::Ident(m), .. }, Token { tok: Tok::Op("."), .. }, Token { tok: Tok::Ident(f), .. }] if m == "mpc" => match (f.as_str(), value) {
                ("version", Value::Str(s)) => self.version = Some(s),
                ("baseMVA", Value::Num(x)) if x.is_finite() && x > 0.0 => self.base_mva = Some(x),
                ("baseMVA", v) => return Err(self.err(line, format!("baseMVA must be a positive number, got {v:?}"))),
                _ => return Err(unsupported(&format!("mpc.{f} may only be set by a matrix literal"))),
            },
            [Token { tok: Tok::Ident(m), .. }, Token { tok: Tok::Op("."), .. }, Token { tok: Tok::Ident(f), .. }, Token { tok: Tok::Op("("), .. }, idx @ .., Token { tok: Tok::Op(")"), .. }]
                if m == "mpc" =>
            {
                let (rows, cols) = Parser { toks: idx, pos: 0, ev: self, depth: 0 }.subscripts(f).map_err(|e| unsupported(&e))?;
                self.assign(f, &rows, &cols, &value).map_err(|e| unsupported(&e))?;
                self.conversions.push(format!("line {line}: {code}"));
            }
            _ => return Err(unsupported("the left side must be a variable, mpc.baseMVA, mpc.version or columns of an mpc matrix")),
        }
        Ok(())
    }

    /// `mpc.F(rows, cols) = value`: MATLAB's subscripted assignment, a scalar broadcasting.
    fn assign(&mut self, field: &str, rows: &[usize], cols: &[usize], value: &Value) -> Result<(), String> {
        let m = self.mats.get_mut(field).ok_or_else(|| format!("mpc.{field} is not defined"))?;
        let (vr, vc) = value.shape();
        let get = |r: usize, c: usize| -> Result<f64, String> {
            match value {
                Value::Num(x) => Ok(*x),
                Value::Mat { cols: nc, data, .. } if (vr, vc) == (rows.len(), cols.len()) => Ok(data[r * nc + c]),
                Value::Mat { .. } => Err(format!("assigning a {vr}x{vc} value to a {}x{} selection", rows.len(), cols.len())),
                Value::Str(_) => Err("a string cannot be stored in a numeric matrix".into()),
            }
        };
        for (ri, &r) in rows.iter().enumerate() {
            for (ci, &c) in cols.iter().enumerate() {
                let x = get(ri, ci)?;
                if !x.is_finite() {
                    return Err(format!("the result at row {}, column {} is {x}", r + 1, c + 1));
                }
                let row = &mut m[r].values;
                // MATLAB grows the matrix with zeros when a column beyond its width is assigned.
                if c >= MAX_COLS {
                    return Err(format!("column {} is past the {MAX_COLS} columns a case matrix may have", c + 1));
                }
                if c >= row.len() {
                    row.resize(c + 1, 0.0);
                }
                row[c] = x;
            }
        }
        Ok(())
    }

    /// Reads matrix rows until the closing bracket. `first` is the text after the opening bracket.
    fn matrix(&mut self, start_line: usize, first: &str, closing: char) -> Result<Vec<Row>> {
        let mut rows = Vec::new();
        let mut chunk = first.to_owned();
        let mut line = start_line;
        loop {
            let (body, done) = match chunk.find(closing) {
                Some(i) => (chunk[..i].to_owned(), true),
                None => (chunk.clone(), false),
            };
            if closing == ']' {
                for piece in body.split(';') {
                    let toks: Vec<&str> = piece.split(|c: char| c.is_whitespace() || c == ',').filter(|s| !s.is_empty()).collect();
                    if toks.is_empty() {
                        continue;
                    }
                    let mut values = Vec::with_capacity(toks.len());
                    for t in toks {
                        let v: f64 = parse_number(t).ok_or_else(|| self.err(line, format!("'{t}' is not a number")))?;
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

/// `mpc.F = [` or `mpc.F = {`: the field and the text from the bracket on.
fn literal_start(code: &str) -> Option<(&str, &str)> {
    let (lhs, rhs) = code.split_once('=')?;
    let field = lhs.trim().strip_prefix("mpc.")?;
    let rhs = rhs.trim_start();
    (field.chars().all(|c| c.is_ascii_alphanumeric() || c == '_') && (rhs.starts_with('[') || rhs.starts_with('{'))).then_some((field, rhs))
}

/// Splits a line at the `;` that end statements (not those inside brackets).
fn split_statements(code: &str) -> Vec<&str> {
    let (mut depth, mut start, mut out) = (0i32, 0, Vec::new());
    for (i, c) in code.char_indices() {
        match c {
            '(' | '[' => depth += 1,
            ')' | ']' => depth -= 1,
            ';' if depth == 0 => {
                out.push(code[start..i].trim());
                start = i + 1;
            }
            _ => {}
        }
    }
    out.push(code[start..].trim());
    out.retain(|s| !s.is_empty());
    out
}

#[derive(Debug, Clone, PartialEq)]
enum Tok {
    Num(f64),
    Ident(String),
    Str(String),
    Op(&'static str),
}

#[derive(Debug, Clone)]
struct Token {
    tok: Tok,
    /// Whitespace precedes it: inside `[...]` that separates elements, as in MATLAB.
    space_before: bool,
}

fn lex(s: &str) -> Result<Vec<Token>, String> {
    const OPS: [&str; 16] = [".*", "./", ".^", "+", "-", "*", "/", "^", "(", ")", "[", "]", ",", ":", "=", "."];
    let b = s.as_bytes();
    let (mut i, mut out) = (0, Vec::<Token>::new());
    let mut space = false;
    while i < b.len() {
        let c = b[i] as char;
        if b[i].is_ascii_whitespace() {
            space = true;
            i += 1;
            continue;
        }
        let start = i;
        let tok = if c.is_ascii_digit() || (c == '.' && b.get(i + 1).is_some_and(u8::is_ascii_digit)) {
            while i < b.len() && (b[i].is_ascii_digit() || b[i] == b'.') {
                i += 1;
            }
            if i < b.len() && (b[i] == b'e' || b[i] == b'E') {
                i += 1;
                if i < b.len() && (b[i] == b'+' || b[i] == b'-') {
                    i += 1;
                }
                while i < b.len() && b[i].is_ascii_digit() {
                    i += 1;
                }
            }
            Tok::Num(s[start..i].parse().map_err(|_| format!("'{}' is not a number", &s[start..i]))?)
        } else if c.is_ascii_alphabetic() || c == '_' {
            while i < b.len() && (b[i].is_ascii_alphanumeric() || b[i] == b'_') {
                i += 1;
            }
            Tok::Ident(s[start..i].to_owned())
        } else if c == '\'' {
            let operand_before = matches!(out.last().map(|t| &t.tok), Some(Tok::Num(_) | Tok::Ident(_) | Tok::Op(")" | "]")));
            if operand_before && !space {
                return Err("transpose (') is not supported".into());
            }
            let end = s[i + 1..].find('\'').ok_or("unterminated string")?;
            i += end + 2;
            Tok::Str(s[start + 1..start + 1 + end].to_owned())
        } else {
            let op = OPS.iter().find(|op| s[i..].starts_with(**op)).ok_or_else(|| format!("'{c}' is not supported"))?;
            i += op.len();
            Tok::Op(op)
        };
        out.push(Token { tok, space_before: space });
        space = false;
    }
    Ok(out)
}

/// Widest matrix and deepest nesting accepted: far beyond any case file, short of exhausting memory
/// or the stack on hostile input.
const MAX_COLS: usize = 1000;
const MAX_DEPTH: usize = 64;

/// Recursive descent over one right-hand side; precedence as MATLAB's: `^` > unary > `* /` > `+ -`.
struct Parser<'t, 'e, 'a> {
    toks: &'t [Token],
    pos: usize,
    ev: &'e Eval<'a>,
    depth: usize,
}

/// A MATLAB elementary function of one real argument.
type Elementary = fn(f64) -> f64;

const FUNCTIONS: [(&str, Elementary); 12] = [
    ("sin", f64::sin),
    ("cos", f64::cos),
    ("tan", f64::tan),
    ("asin", f64::asin),
    ("acos", f64::acos),
    ("atan", f64::atan),
    ("sqrt", f64::sqrt),
    ("exp", f64::exp),
    ("log", f64::ln),
    ("log10", f64::log10),
    ("abs", f64::abs),
    ("round", f64::round),
];

impl Parser<'_, '_, '_> {
    fn peek(&self) -> Option<&Tok> {
        self.toks.get(self.pos).map(|t| &t.tok)
    }

    fn is_op(&self, op: &str) -> bool {
        matches!(self.peek(), Some(Tok::Op(o)) if *o == op)
    }

    fn expect(&mut self, op: &str) -> Result<(), String> {
        if self.is_op(op) {
            self.pos += 1;
            Ok(())
        } else {
            Err(format!("expected '{op}'"))
        }
    }

    fn whole(mut self) -> Result<Value, String> {
        let v = self.expr(false)?;
        if self.pos != self.toks.len() {
            return Err(format!("unexpected {:?}", self.toks[self.pos].tok));
        }
        Ok(v)
    }

    /// Inside `[...]`, `a -b` is two elements and `a - b` one, as MATLAB reads them.
    fn starts_element(&self) -> bool {
        let (Some(op), Some(next)) = (self.toks.get(self.pos), self.toks.get(self.pos + 1)) else { return false };
        matches!(op.tok, Tok::Op("+" | "-")) && op.space_before && !next.space_before
    }

    fn expr(&mut self, in_brackets: bool) -> Result<Value, String> {
        self.depth += 1;
        if self.depth > MAX_DEPTH {
            return Err(format!("expression nested deeper than {MAX_DEPTH}"));
        }
        let v = self.sum(in_brackets);
        self.depth -= 1;
        v
    }

    fn sum(&mut self, in_brackets: bool) -> Result<Value, String> {
        let mut v = self.term(in_brackets)?;
        while let Some(Tok::Op(op @ ("+" | "-"))) = self.peek().cloned() {
            if in_brackets && self.starts_element() {
                break;
            }
            self.pos += 1;
            let w = self.term(in_brackets)?;
            v = binary(&v, &w, op)?;
        }
        Ok(v)
    }

    fn term(&mut self, in_brackets: bool) -> Result<Value, String> {
        let mut v = self.unary(in_brackets)?;
        while let Some(Tok::Op(op @ ("*" | "/" | ".*" | "./"))) = self.peek().cloned() {
            self.pos += 1;
            let w = self.unary(in_brackets)?;
            v = binary(&v, &w, op)?;
        }
        Ok(v)
    }

    fn unary(&mut self, in_brackets: bool) -> Result<Value, String> {
        if self.is_op("-") || self.is_op("+") {
            let neg = self.is_op("-");
            self.pos += 1;
            self.depth += 1;
            if self.depth > MAX_DEPTH {
                return Err(format!("expression nested deeper than {MAX_DEPTH}"));
            }
            let v = self.unary(in_brackets)?;
            self.depth -= 1;
            return if neg { binary(&Value::Num(-1.0), &v, "*") } else { Ok(v) };
        }
        self.power(in_brackets)
    }

    fn power(&mut self, in_brackets: bool) -> Result<Value, String> {
        let v = self.primary()?;
        if let Some(Tok::Op(op @ ("^" | ".^"))) = self.peek().cloned() {
            self.pos += 1;
            let w = if self.is_op("-") { self.unary(in_brackets)? } else { self.primary()? };
            return binary(&v, &w, op);
        }
        Ok(v)
    }

    fn primary(&mut self) -> Result<Value, String> {
        let tok = self.peek().cloned().ok_or("expression ends too early")?;
        self.pos += 1;
        match tok {
            Tok::Num(x) => Ok(Value::Num(x)),
            Tok::Str(s) => Ok(Value::Str(s)),
            Tok::Op("(") => {
                let v = self.expr(false)?;
                self.expect(")")?;
                Ok(v)
            }
            Tok::Op("[") => self.row_vector(),
            Tok::Ident(name) if name == "mpc" => {
                self.expect(".")?;
                let Some(Tok::Ident(f)) = self.peek().cloned() else { return Err("expected a field after 'mpc.'".into()) };
                self.pos += 1;
                if f == "baseMVA" {
                    return self.ev.base_mva.map(Value::Num).ok_or_else(|| "mpc.baseMVA is used before it is set".into());
                }
                self.expect("(")?;
                let (rows, cols) = self.subscripts(&f)?;
                self.expect(")")?;
                let m = &self.ev.mats[&f];
                let mut data = Vec::with_capacity(rows.len() * cols.len());
                for &r in &rows {
                    for &c in &cols {
                        data.push(*m[r].values.get(c).ok_or_else(|| format!("mpc.{f} has no column {}", c + 1))?);
                    }
                }
                Ok(if data.len() == 1 { Value::Num(data[0]) } else { Value::Mat { rows: rows.len(), cols: cols.len(), data } })
            }
            Tok::Ident(name) => {
                if let Some((_, f)) = FUNCTIONS.iter().find(|(n, _)| *n == name) {
                    self.expect("(")?;
                    let v = self.expr(false)?;
                    self.expect(")")?;
                    return Ok(map(v, *f));
                }
                match (name.as_str(), self.ev.vars.get(&name)) {
                    (_, Some(&x)) => Ok(Value::Num(x)),
                    ("pi", None) => Ok(Value::Num(std::f64::consts::PI)),
                    _ => Err(format!("'{name}' is not defined (known: scalar variables, MATPOWER column names, {})", FUNCTIONS.map(|f| f.0).join(", "))),
                }
            }
            Tok::Op(o) => Err(format!("unexpected '{o}'")),
        }
    }

    /// `[a b, c]`: a row vector of scalars.
    fn row_vector(&mut self) -> Result<Value, String> {
        let mut data = Vec::new();
        while !self.is_op("]") {
            if self.is_op(",") {
                self.pos += 1;
                continue;
            }
            match self.expr(true)? {
                Value::Num(x) => data.push(x),
                _ => return Err("only scalars may be listed in [...]".into()),
            }
        }
        self.pos += 1;
        Ok(Value::Mat { rows: 1, cols: data.len(), data })
    }

    /// `(rows, cols)` of an mpc matrix: each `:`, a scalar or a `[...]` list, 1-based.
    fn subscripts(&mut self, field: &str) -> Result<(Vec<usize>, Vec<usize>), String> {
        let m = self.ev.mats.get(field).ok_or_else(|| format!("mpc.{field} is not defined (only matrix fields given by a literal can be indexed)"))?;
        let n_rows = m.len();
        let rows = self.subscript(n_rows, "row")?;
        self.expect(",")?;
        let cols = self.subscript(usize::MAX, "column")?;
        if let Some(&r) = rows.iter().find(|&&r| r >= n_rows) {
            return Err(format!("mpc.{field} has {n_rows} rows, row {} was asked for", r + 1));
        }
        Ok((rows, cols))
    }

    fn subscript(&mut self, all: usize, what: &str) -> Result<Vec<usize>, String> {
        if self.is_op(":") {
            self.pos += 1;
            return if all == usize::MAX { Err(format!("':' as the {what} subscript is not supported")) } else { Ok((0..all).collect()) };
        }
        let v = self.expr(false)?;
        let list = match v {
            Value::Num(x) => vec![x],
            Value::Mat { data, .. } => data,
            Value::Str(_) => return Err(format!("a string is not a {what} index")),
        };
        list.into_iter().map(|x| if x >= 1.0 && x.fract() == 0.0 && x < 1e6 { Ok(x as usize - 1) } else { Err(format!("{x} is not a valid {what} index")) }).collect()
    }
}

fn map(v: Value, f: impl Fn(f64) -> f64) -> Value {
    match v {
        Value::Num(x) => Value::Num(f(x)),
        Value::Mat { rows, cols, data } => Value::Mat { rows, cols, data: data.into_iter().map(f).collect() },
        s => s,
    }
}

/// MATLAB arithmetic on the subset: scalars with anything, matrices with same-shaped matrices
/// element-wise. True matrix products and divisions are refused.
fn binary(a: &Value, b: &Value, op: &str) -> Result<Value, String> {
    let f = |x: f64, y: f64| match op {
        "+" => x + y,
        "-" => x - y,
        "*" | ".*" => x * y,
        "/" | "./" => x / y,
        _ => x.powf(y),
    };
    match (a, b) {
        (Value::Num(x), Value::Num(y)) => Ok(Value::Num(f(*x, *y))),
        (Value::Mat { rows, cols, data }, Value::Num(y)) => Ok(Value::Mat { rows: *rows, cols: *cols, data: data.iter().map(|&x| f(x, *y)).collect() }),
        (Value::Num(x), Value::Mat { rows, cols, data }) if op != "/" && op != "^" => Ok(Value::Mat { rows: *rows, cols: *cols, data: data.iter().map(|&y| f(*x, y)).collect() }),
        (Value::Mat { rows, cols, data }, Value::Mat { rows: r2, cols: c2, data: d2 }) if (rows, cols) == (r2, c2) && matches!(op, "+" | "-" | ".*" | "./" | ".^") => {
            Ok(Value::Mat { rows: *rows, cols: *cols, data: data.iter().zip(d2).map(|(&x, &y)| f(x, y)).collect() })
        }
        _ => Err(format!("'{op}' between a {:?} and a {:?} value is not supported (only scalar and element-wise arithmetic)", a.shape(), b.shape())),
    }
}

/// A matrix literal's number. NaN is accepted as MATLAB does (pandapower writes it in columns the
/// power flow does not use, such as a generator's MBASE); [`crate::Network`] refuses it, naming
/// the line, in any column it uses.
fn parse_number(t: &str) -> Option<f64> {
    match t {
        "Inf" | "inf" => Some(f64::INFINITY),
        "-Inf" | "-inf" => Some(f64::NEG_INFINITY),
        "NaN" | "nan" => Some(f64::NAN),
        _ => t.parse().ok().filter(|x: &f64| x.is_finite()),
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

#[cfg(test)]
mod tests {
    use super::*;

    const TINY: &str = "function mpc = tiny\nmpc.version = '2';\nmpc.baseMVA = 10;\nmpc.bus = [\n 1 3 0 0 0 0 1 1 0 12.66 1 1 1;\n 2 1 100 60 0 0 1 1 0 12.66 1 1.1 0.9;\n];\nmpc.gen = [\n 1 0 0 10 -10 1 100 1 10 0;\n];\nmpc.branch = [\n 1 2 0.0922 0.0470 0 0 0 0 0 0 1 -360 360;\n];\n";
    const IDX: &str = "[PQ, PV, REF, NONE, BUS_I, BUS_TYPE, PD, QD, GS, BS, BUS_AREA, VM, ...\n    VA, BASE_KV, ZONE, VMAX, VMIN, LAM_P, LAM_Q, MU_VMAX, MU_VMIN] = idx_bus;\n[F_BUS, T_BUS, BR_R, BR_X, BR_B, RATE_A, RATE_B, RATE_C, ...\n    TAP, SHIFT, BR_STATUS, PF, QF, PT, QT, MU_SF, MU_ST, ...\n    ANGMIN, ANGMAX, MU_ANGMIN, MU_ANGMAX] = idx_brch;\n";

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
            "{TINY}{IDX}Vbase = mpc.bus(1, BASE_KV) * 1e3;\nSbase = mpc.baseMVA * 1e6;\nmpc.branch(:, [BR_R BR_X]) = mpc.branch(:, [BR_R BR_X]) / (Vbase^2 / Sbase);\nmpc.bus(:, [PD, QD]) = mpc.bus(:, [PD, QD]) / 1e3;\n"
        );
        let c = MatpowerCase::parse(&text, "tiny.m").unwrap();
        assert_eq!(c.conversions.len(), 2);
        assert!((c.bus[1].values[bus_col::PD] - 0.1).abs() < 1e-15);
        let zbase = 12.66f64 * 12.66 / 10.0;
        assert!((c.branch[0].values[branch_col::BR_R] - 0.0922 / zbase).abs() < 1e-15);
    }

    /// case141's tail: Q from a power factor, then P scaled; checked against the closed form.
    #[test]
    fn power_factor_tail_is_evaluated_in_order() {
        let text = format!("{TINY}{IDX}pf = 0.85;\nmpc.bus(:, QD) = mpc.bus(:, PD) * sin(acos(pf));\nmpc.bus(:, PD) = mpc.bus(:, PD) * pf;\n");
        let c = MatpowerCase::parse(&text, "pf.m").unwrap();
        let q = 100.0 * (1.0f64 - 0.85 * 0.85).sqrt();
        assert!((c.bus[1].values[bus_col::QD] - q).abs() < 1e-12);
        assert!((c.bus[1].values[bus_col::PD] - 85.0).abs() < 1e-12);
        assert_eq!(c.conversions.len(), 2);
    }

    #[test]
    fn arithmetic_follows_matlab_precedence() {
        let text = format!("{TINY}a = 2 + 3 * 2 ^ 2 - -1;\nb = (1 - 2) / 4;\nmpc.bus(2, [PD QD]) = [a -b];\n[PQ, PV, REF, NONE, BUS_I, BUS_TYPE, PD, QD] = idx_bus;\n");
        // PD/QD are used before idx_bus defines them: refused, naming the line.
        let e = MatpowerCase::parse(&text, "p.m").unwrap_err().to_string();
        assert!(e.contains("p.m:16") && e.contains("'PD' is not defined"), "{e}");
        let text = format!("{TINY}{IDX}a = 2 + 3 * 2 ^ 2 - -1;\nb = (1 - 2) / 4;\nmpc.bus(2, [PD QD]) = [a -b];\n");
        let c = MatpowerCase::parse(&text, "p.m").unwrap();
        assert_eq!(c.bus[1].values[bus_col::PD], 15.0);
        assert_eq!(c.bus[1].values[bus_col::QD], 0.25);
    }

    #[test]
    fn unknown_statement_names_its_line() {
        for (stmt, why) in [
            ("disp(1)", "only assignments"),
            ("if x > 1", "'>' is not supported"),
            ("mpc.bus = loadcase('x');", "'loadcase' is not defined"),
            ("x = mpc.bus(:, PD) * mpc.bus(:, QD);", "'*' between"),
            ("y = foo(3);", "'foo' is not defined"),
            ("mpc.bus(:, PD) = mpc.bus(:, PD)';", "transpose"),
        ] {
            let text = format!("{TINY}{IDX}{stmt}\n");
            let e = MatpowerCase::parse(&text, "tiny.m").unwrap_err().to_string();
            assert!(e.contains("tiny.m:19") && e.contains("unsupported MATLAB statement") && e.contains(why), "{stmt}: {e}");
        }
    }

    /// Hostile input is an error, never a panic, a stack overflow or a huge allocation.
    #[test]
    fn hostile_statements_are_errors() {
        let deep = format!("x = {}1{};", "(".repeat(10_000), ")".repeat(10_000));
        let neg = format!("x = {}1;", "-".repeat(10_000));
        for stmt in [deep.as_str(), neg.as_str(), "[ = idx_bus;", "mpc.bus(1, 999999) = 1;", "x = 'a\u{85}\u{a0}b';", "x\u{85} = 1;", "x = [1 2;"] {
            let text = format!("{TINY}{stmt}\n");
            assert!(MatpowerCase::parse(&text, "h.m").is_err(), "{stmt}");
        }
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
