//! The statement interpreter: reads a master file (following `Redirect` and
//! `Compile`) into a [`Circuit`]. Anything outside the supported subset is an
//! error naming the file, line, element and property.

use crate::lex::{self, Param};
use crate::model::*;
use crate::DssError;
use std::collections::HashMap;
use std::path::{Path, PathBuf};

#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Kind {
    Vsource,
    LineCode,
    Line,
    Load,
    Transformer,
    Capacitor,
    RegControl,
}

impl Kind {
    fn parse(s: &str) -> Option<Kind> {
        Some(match s.to_ascii_lowercase().as_str() {
            "circuit" | "vsource" => Kind::Vsource,
            "linecode" => Kind::LineCode,
            "line" => Kind::Line,
            "load" => Kind::Load,
            "transformer" => Kind::Transformer,
            "capacitor" => Kind::Capacitor,
            "regcontrol" => Kind::RegControl,
            _ => return None,
        })
    }
    pub fn class(self) -> &'static str {
        match self {
            Kind::Vsource => "Vsource",
            Kind::LineCode => "LineCode",
            Kind::Line => "Line",
            Kind::Load => "Load",
            Kind::Transformer => "Transformer",
            Kind::Capacitor => "Capacitor",
            Kind::RegControl => "RegControl",
        }
    }
    fn props(self) -> &'static [&'static str] {
        match self {
            Kind::Vsource => VSOURCE_PROPS,
            Kind::LineCode => LINECODE_PROPS,
            Kind::Line => LINE_PROPS,
            Kind::Load => LOAD_PROPS,
            Kind::Transformer => TRANSFORMER_PROPS,
            Kind::Capacitor => CAPACITOR_PROPS,
            Kind::RegControl => REGCONTROL_PROPS,
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ControlMode {
    Static,
    Off,
}

/// A terminal opened by the `Open` statement.
#[derive(Debug, Clone)]
pub struct Opening {
    pub kind: Kind,
    pub index: usize,
    pub terminal: usize,
    /// `None`: every conductor of the terminal.
    pub conductor: Option<usize>,
}

/// Everything a script defined, in definition order.
#[derive(Debug, Clone)]
pub struct Circuit {
    pub name: String,
    pub base_freq: f64,
    pub source: Vsource,
    pub linecodes: Vec<LineCode>,
    pub lines: Vec<Line>,
    pub loads: Vec<Load>,
    pub transformers: Vec<Transformer>,
    pub capacitors: Vec<Capacitor>,
    pub regcontrols: Vec<RegControl>,
    /// Circuit elements in definition order (buses are numbered in this order).
    pub order: Vec<(Kind, usize)>,
    index: HashMap<(Kind, String), usize>,
    pub voltage_bases: Vec<f64>,
    pub bus_coords: Vec<(String, f64, f64)>,
    pub control_mode: ControlMode,
    pub max_control_iter: usize,
    pub tolerance: f64,
    pub max_iterations: usize,
    pub openings: Vec<Opening>,
    /// `Solve` statements met (the solve itself is the caller's).
    pub solve_statements: usize,
    pub calc_voltage_bases: bool,
    /// Where each element was defined: `class.name` (lower case) -> (file, line).
    pub defined_at: HashMap<String, (String, usize)>,
}

const SET_OPTIONS: &[&str] = &["defaultbasefrequency", "basefrequency", "voltagebases", "maxcontroliter", "controlmode", "tolerance", "maxiterations", "mode"];

struct Ctx<'a> {
    file: &'a str,
    line: usize,
}

impl Ctx<'_> {
    fn err(&self, msg: impl Into<String>) -> DssError {
        DssError::Input { file: self.file.to_string(), line: self.line, msg: msg.into() }
    }
}

impl Circuit {
    fn empty() -> Circuit {
        Circuit {
            name: String::new(),
            base_freq: 60.0,
            source: Vsource::new("source"),
            linecodes: vec![],
            lines: vec![],
            loads: vec![],
            transformers: vec![],
            capacitors: vec![],
            regcontrols: vec![],
            order: vec![],
            index: HashMap::new(),
            voltage_bases: vec![],
            bus_coords: vec![],
            control_mode: ControlMode::Static,
            max_control_iter: 10,
            tolerance: 1e-4,
            max_iterations: 15,
            openings: vec![],
            solve_statements: 0,
            calc_voltage_bases: false,
            defined_at: HashMap::new(),
        }
    }

    /// Reads a master file; relative `Redirect`/`Compile`/`BusCoords` paths
    /// are taken from the directory of the file that names them.
    pub fn from_file(path: impl AsRef<Path>) -> Result<Circuit, DssError> {
        let mut c = Circuit::empty();
        let mut st = State { active: None, defined: false };
        c.run_file(path.as_ref(), &mut st, 0)?;
        if !st.defined {
            return Err(DssError::Model(format!("{}: no circuit defined (New Circuit.name)", path.as_ref().display())));
        }
        Ok(c)
    }

    /// Reads script text as if it were a file named `name` in `dir`.
    pub fn from_str(text: &str, name: &str, dir: impl AsRef<Path>) -> Result<Circuit, DssError> {
        let mut c = Circuit::empty();
        let mut st = State { active: None, defined: false };
        c.run_text(text, name, dir.as_ref(), &mut st, 0)?;
        if !st.defined {
            return Err(DssError::Model(format!("{name}: no circuit defined (New Circuit.name)")));
        }
        Ok(c)
    }

    pub fn lookup(&self, kind: Kind, name: &str) -> Option<usize> {
        self.index.get(&(kind, name.to_ascii_lowercase())).copied()
    }

    fn run_file(&mut self, path: &Path, st: &mut State, depth: usize) -> Result<(), DssError> {
        let text = std::fs::read_to_string(path).map_err(|e| DssError::Io { file: path.display().to_string(), err: e })?;
        let dir = path.parent().map(Path::to_path_buf).unwrap_or_default();
        let name = path.file_name().map(|s| s.to_string_lossy().to_string()).unwrap_or_default();
        self.run_text(&text, &name, &dir, st, depth)
    }

    fn run_text(&mut self, text: &str, file: &str, dir: &Path, st: &mut State, depth: usize) -> Result<(), DssError> {
        if depth > 16 {
            return Err(DssError::Model(format!("{file}: Redirect nested more than 16 deep")));
        }
        let mut in_block_comment = false;
        for (ln, raw) in text.lines().enumerate() {
            let ctx = Ctx { file, line: ln + 1 };
            let mut line = raw.trim();
            if in_block_comment {
                if let Some(p) = line.find("*/") {
                    in_block_comment = false;
                    line = line[p + 2..].trim();
                } else {
                    continue;
                }
            }
            if line.starts_with("/*") {
                if let Some(p) = line.find("*/") {
                    line = line[p + 2..].trim();
                } else {
                    in_block_comment = true;
                    continue;
                }
            }
            let line = lex::strip_comment(line).trim();
            if line.is_empty() {
                continue;
            }
            let (cmd, rest) = match line.find(|c: char| c.is_whitespace()) {
                Some(p) => (&line[..p], line[p..].trim()),
                None => (line, ""),
            };
            let lc = cmd.to_ascii_lowercase();
            let head: String = line.split_whitespace().take(2).collect::<Vec<_>>().join(" ");
            let ps = |s: &str| lex::params(s).map_err(|e| ctx.err(format!("{head}: {e}")));
            match lc.as_str() {
                "~" | "more" | "m" => {
                    let Some((k, i)) = st.active else {
                        return Err(ctx.err("'~' continues no element"));
                    };
                    self.apply(k, i, &ps(rest)?, &ctx)?;
                }
                "clear" => {
                    *self = Circuit::empty();
                    *st = State { active: None, defined: false };
                }
                "new" => {
                    let p = ps(rest)?;
                    self.new_element(&p, st, &ctx)?;
                }
                "edit" => {
                    let p = ps(rest)?;
                    let (k, i) = self.target(p.first(), &ctx)?;
                    st.active = Some((k, i));
                    self.apply(k, i, &p[1..], &ctx)?;
                }
                "redirect" | "compile" => {
                    let p = ps(rest)?;
                    let f = p.first().ok_or_else(|| ctx.err(format!("{cmd} needs a file name")))?;
                    let path: PathBuf = dir.join(f.value.replace('\\', "/"));
                    self.run_file(&path, st, depth + 1).map_err(|e| match e {
                        DssError::Io { file, err } => ctx.err(format!("{cmd} {file}: {err}")),
                        e => e,
                    })?;
                }
                "set" => {
                    for p in ps(rest)? {
                        self.set_option(&p, &ctx)?;
                    }
                }
                "solve" => {
                    if !rest.is_empty() {
                        return Err(ctx.err("Solve takes no options here (use Set)"));
                    }
                    self.solve_statements += 1;
                }
                "calcv" | "calcvoltagebases" => self.calc_voltage_bases = true,
                "buscoords" => {
                    let p = ps(rest)?;
                    let f = p.first().ok_or_else(|| ctx.err("BusCoords needs a file name"))?;
                    let path = dir.join(f.value.replace('\\', "/"));
                    self.read_coords(&path).map_err(|e| match e {
                        DssError::Io { file, err } => ctx.err(format!("BusCoords {file}: {err}")),
                        e => e,
                    })?;
                }
                "open" => {
                    let p = ps(rest)?;
                    self.open(&p, &ctx)?;
                }
                _ => {
                    // `Class.Name.property=value ...` edits an element.
                    let p = ps(line)?;
                    match p.first() {
                        Some(Param { name: Some(n), .. }) if n.matches('.').count() >= 2 => {
                            let dot = n.rfind('.').unwrap();
                            let target = Param { name: None, value: n[..dot].to_string(), quoted: false };
                            let (k, i) = self.target(Some(&target), &ctx)?;
                            let mut first = p[0].clone();
                            first.name = Some(n[dot + 1..].to_string());
                            let mut all = vec![first];
                            all.extend_from_slice(&p[1..]);
                            st.active = Some((k, i));
                            self.apply(k, i, &all, &ctx)?;
                        }
                        _ => return Err(ctx.err(format!("unknown command '{cmd}'"))),
                    }
                }
            }
        }
        Ok(())
    }

    fn target(&self, p: Option<&Param>, ctx: &Ctx) -> Result<(Kind, usize), DssError> {
        let p = p.ok_or_else(|| ctx.err("missing Class.Name"))?;
        let v = &p.value;
        let (cls, name) = v.split_once('.').ok_or_else(|| ctx.err(format!("'{v}' is not Class.Name")))?;
        let kind = Kind::parse(cls).ok_or_else(|| ctx.err(format!("unknown element class '{cls}' in '{v}'")))?;
        if kind == Kind::Vsource {
            return Ok((Kind::Vsource, 0));
        }
        let i = self.lookup(kind, name).ok_or_else(|| ctx.err(format!("{}.{name} is not defined", kind.class())))?;
        Ok((kind, i))
    }

    fn new_element(&mut self, p: &[Param], st: &mut State, ctx: &Ctx) -> Result<(), DssError> {
        let first = p.first().ok_or_else(|| ctx.err("New needs Class.Name"))?;
        let spec = match &first.name {
            None => first.value.clone(),
            Some(n) if n.eq_ignore_ascii_case("object") => first.value.clone(),
            Some(n) => return Err(ctx.err(format!("New: expected Class.Name, found property '{n}'"))),
        };
        let (cls, name) = spec.split_once('.').ok_or_else(|| ctx.err(format!("'{spec}' is not Class.Name")))?;
        if name.is_empty() {
            return Err(ctx.err(format!("'{spec}' has no name")));
        }
        let lname = name.to_ascii_lowercase();
        let kind = Kind::parse(cls).ok_or_else(|| ctx.err(format!("unsupported element class '{cls}' (New {spec})")))?;
        let f = self.base_freq;
        let idx = match kind {
            Kind::Vsource => {
                if !cls.eq_ignore_ascii_case("circuit") {
                    return Err(ctx.err(format!("New {spec}: only the circuit's own source is supported")));
                }
                if st.defined {
                    return Err(ctx.err(format!("New {spec}: a circuit is already defined (use Clear)")));
                }
                self.name = lname.clone();
                self.source = Vsource::new("source");
                st.defined = true;
                0
            }
            _ => {
                if !st.defined {
                    return Err(ctx.err(format!("New {spec} before New Circuit")));
                }
                if self.lookup(kind, &lname).is_some() {
                    return Err(ctx.err(format!("{}.{lname} is already defined", kind.class())));
                }
                let i = match kind {
                    Kind::LineCode => {
                        self.linecodes.push(LineCode::new(&lname, f));
                        self.linecodes.len() - 1
                    }
                    Kind::Line => {
                        self.lines.push(Line::new(&lname, f));
                        self.lines.len() - 1
                    }
                    Kind::Load => {
                        self.loads.push(Load::new(&lname));
                        self.loads.len() - 1
                    }
                    Kind::Transformer => {
                        self.transformers.push(Transformer::new(&lname));
                        self.transformers.len() - 1
                    }
                    Kind::Capacitor => {
                        self.capacitors.push(Capacitor::new(&lname));
                        self.capacitors.len() - 1
                    }
                    Kind::RegControl => {
                        self.regcontrols.push(RegControl::new(&lname));
                        self.regcontrols.len() - 1
                    }
                    Kind::Vsource => unreachable!(),
                };
                self.index.insert((kind, lname.clone()), i);
                if !matches!(kind, Kind::LineCode | Kind::RegControl) {
                    self.order.push((kind, i));
                }
                i
            }
        };
        st.active = Some((kind, idx));
        let key = format!("{}.{}", kind.class(), if kind == Kind::Vsource { "source" } else { &lname }).to_ascii_lowercase();
        self.defined_at.insert(key, (ctx.file.to_string(), ctx.line));
        self.apply(kind, idx, &p[1..], ctx)
    }

    fn element_name(&self, kind: Kind, i: usize) -> String {
        let n = match kind {
            Kind::Vsource => "source".to_string(),
            Kind::LineCode => self.linecodes[i].name.clone(),
            Kind::Line => self.lines[i].name.clone(),
            Kind::Load => self.loads[i].name.clone(),
            Kind::Transformer => self.transformers[i].name.clone(),
            Kind::Capacitor => self.capacitors[i].name.clone(),
            Kind::RegControl => self.regcontrols[i].name.clone(),
        };
        format!("{}.{}", kind.class(), n)
    }

    fn apply(&mut self, kind: Kind, i: usize, params: &[Param], ctx: &Ctx) -> Result<(), DssError> {
        let f = self.base_freq;
        for p in params {
            let elem = self.element_name(kind, i);
            let Some(pname) = &p.name else {
                return Err(ctx.err(format!("{elem}: positional value '{}' (write property=value)", p.value)));
            };
            let prop = resolve(pname, kind.props()).ok_or_else(|| ctx.err(format!("{elem}: unknown property '{pname}'")))?;
            let wrap = |e: String| ctx.err(format!("{elem}: property '{pname}': {e}"));
            if prop == "like" {
                let other = self.lookup(kind, &p.value).ok_or_else(|| wrap(format!("{}.{} is not defined", kind.class(), p.value)))?;
                match kind {
                    Kind::LineCode => {
                        let name = self.linecodes[i].name.clone();
                        self.linecodes[i] = LineCode { name, ..self.linecodes[other].clone() };
                    }
                    Kind::Line => {
                        let name = self.lines[i].name.clone();
                        self.lines[i] = Line { name, ..self.lines[other].clone() };
                    }
                    Kind::Load => {
                        let name = self.loads[i].name.clone();
                        self.loads[i] = Load { name, ..self.loads[other].clone() };
                    }
                    Kind::Transformer => {
                        let name = self.transformers[i].name.clone();
                        self.transformers[i] = Transformer { name, ..self.transformers[other].clone() };
                    }
                    Kind::Capacitor => {
                        let name = self.capacitors[i].name.clone();
                        self.capacitors[i] = Capacitor { name, ..self.capacitors[other].clone() };
                    }
                    Kind::RegControl => {
                        let name = self.regcontrols[i].name.clone();
                        self.regcontrols[i] = RegControl { name, ..self.regcontrols[other].clone() };
                    }
                    Kind::Vsource => return Err(wrap("not supported for the source".into())),
                }
                continue;
            }
            let r = match kind {
                Kind::Vsource => self.source.set(prop, p, f),
                Kind::LineCode => self.linecodes[i].set(prop, p),
                Kind::Line => {
                    let lc = self.lookup(Kind::LineCode, &p.value).map(|k| self.linecodes[k].clone());
                    self.lines[i].set(prop, p, lc.as_ref())
                }
                Kind::Load => self.loads[i].set(prop, p),
                Kind::Transformer => self.transformers[i].set(prop, p),
                Kind::Capacitor => self.capacitors[i].set(prop, p),
                Kind::RegControl => self.regcontrols[i].set(prop, p),
            };
            r.map_err(wrap)?;
        }
        Ok(())
    }

    fn set_option(&mut self, p: &Param, ctx: &Ctx) -> Result<(), DssError> {
        let Some(n) = &p.name else {
            return Err(ctx.err(format!("Set: positional value '{}'", p.value)));
        };
        let opt = resolve(n, SET_OPTIONS).ok_or_else(|| ctx.err(format!("Set: unsupported option '{n}'")))?;
        let wrap = |e: String| ctx.err(format!("Set {n}: {e}"));
        match opt {
            "defaultbasefrequency" | "basefrequency" => {
                let v = lex::number(&p.value).map_err(wrap)?;
                if v <= 0.0 {
                    return Err(wrap("must be positive".into()));
                }
                self.base_freq = v;
            }
            "voltagebases" => {
                let v = lex::array(&p.value).map_err(wrap)?;
                if v.iter().any(|x| *x <= 0.0) {
                    return Err(wrap("voltage bases must be positive".into()));
                }
                self.voltage_bases = v;
            }
            "maxcontroliter" => self.max_control_iter = lex::number(&p.value).map_err(wrap)? as usize,
            "maxiterations" => self.max_iterations = lex::number(&p.value).map_err(wrap)? as usize,
            "tolerance" => self.tolerance = lex::number(&p.value).map_err(wrap)?,
            "controlmode" => {
                self.control_mode = match p.value.to_ascii_lowercase().as_str() {
                    "static" => ControlMode::Static,
                    "off" => ControlMode::Off,
                    v => return Err(wrap(format!("'{v}' is not supported (static, off)"))),
                }
            }
            "mode" => {
                if !p.value.to_ascii_lowercase().starts_with("snap") {
                    return Err(wrap("only snapshot mode is supported".into()));
                }
            }
            _ => unreachable!(),
        }
        Ok(())
    }

    fn read_coords(&mut self, path: &Path) -> Result<(), DssError> {
        let text = std::fs::read_to_string(path).map_err(|e| DssError::Io { file: path.display().to_string(), err: e })?;
        let file = path.file_name().map(|s| s.to_string_lossy().to_string()).unwrap_or_default();
        for (ln, line) in text.lines().enumerate() {
            let ctx = Ctx { file: &file, line: ln + 1 };
            let w = lex::words(lex::strip_comment(line));
            if w.is_empty() {
                continue;
            }
            if w.len() < 3 {
                return Err(ctx.err("bus coordinates need: bus, x, y"));
            }
            let x = lex::number(&w[1]).map_err(|e| ctx.err(format!("bus {}: x: {e}", w[0])))?;
            let y = lex::number(&w[2]).map_err(|e| ctx.err(format!("bus {}: y: {e}", w[0])))?;
            self.bus_coords.push((w[0].to_ascii_lowercase(), x, y));
        }
        Ok(())
    }

    fn open(&mut self, p: &[Param], ctx: &Ctx) -> Result<(), DssError> {
        let (kind, index) = self.target(p.first(), ctx)?;
        if !matches!(kind, Kind::Line | Kind::Transformer) {
            return Err(ctx.err(format!("Open: only lines and transformers can be opened, not {}", kind.class())));
        }
        let mut terminal = None;
        let mut conductor = None;
        for (k, q) in p[1..].iter().enumerate() {
            let which = match q.name.as_deref().map(|s| s.to_ascii_lowercase()) {
                Some(n) if "terminal".starts_with(&n) => 0,
                Some(n) if "conductor".starts_with(&n) => 1,
                Some(n) => return Err(ctx.err(format!("Open: unknown option '{n}'"))),
                None => k,
            };
            let v = lex::number(&q.value).map_err(|e| ctx.err(format!("Open: {e}")))?;
            if v < 1.0 || v.fract() != 0.0 {
                return Err(ctx.err(format!("Open: '{}' is not a terminal/conductor number", q.value)));
            }
            if which == 0 {
                terminal = Some(v as usize);
            } else {
                conductor = Some(v as usize);
            }
        }
        let terminal = terminal.ok_or_else(|| ctx.err("Open: terminal= is required"))?;
        let nterm = if kind == Kind::Line { 2 } else { self.transformers[index].windings.len() };
        if terminal > nterm {
            return Err(ctx.err(format!("Open {}: terminal {terminal} > {nterm}", self.element_name(kind, index))));
        }
        self.openings.push(Opening { kind, index, terminal, conductor });
        Ok(())
    }
}

struct State {
    active: Option<(Kind, usize)>,
    defined: bool,
}
