//! Circuit elements as the OpenDSS subset defines them, with OpenDSS's defaults
//! and the side effects its property setters have (the order of properties
//! matters: e.g. `Switch=y` resets impedances that later properties override).

use crate::lex::{self, Param};
use num_complex::Complex64 as C;

/// Length units, OpenDSS codes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Units {
    None,
    Mi,
    Kft,
    Km,
    M,
    Ft,
    In,
    Cm,
    Mm,
}

impl Units {
    pub fn parse(v: &str) -> Result<Units, String> {
        let s = v.trim().to_ascii_lowercase();
        Ok(match s.as_str() {
            "none" | "no" => Units::None,
            "mi" | "mile" | "miles" => Units::Mi,
            "kft" => Units::Kft,
            "km" => Units::Km,
            "m" | "meter" | "meters" => Units::M,
            "ft" | "feet" => Units::Ft,
            "in" | "inch" | "inches" => Units::In,
            "cm" => Units::Cm,
            "mm" => Units::Mm,
            _ => return Err(format!("unknown length unit '{v}'")),
        })
    }
    fn to_meters(self) -> f64 {
        match self {
            Units::Mi => 1609.344,
            Units::Kft => 304.8,
            Units::Km => 1000.0,
            Units::M | Units::None => 1.0,
            Units::Ft => 0.3048,
            Units::In => 0.0254,
            Units::Cm => 0.01,
            Units::Mm => 0.001,
        }
    }
    /// OpenDSS `ConvertLineUnits`: 1 when either side has no units.
    pub fn convert(from: Units, to: Units) -> f64 {
        if from == Units::None || to == Units::None {
            1.0
        } else {
            from.to_meters() / to.to_meters()
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Conn {
    Wye,
    Delta,
}

fn conn(v: &str) -> Result<Conn, String> {
    match v.trim().to_ascii_lowercase().as_str() {
        "wye" | "y" | "ln" | "star" => Ok(Conn::Wye),
        "delta" | "d" | "ll" => Ok(Conn::Delta),
        _ => Err(format!("'{v}' is not wye or delta")),
    }
}

/// A bus reference `name.n1.n2...`, lower-cased; node numbers must be whole numbers.
pub fn bus(v: &str) -> Result<String, String> {
    let mut parts = v.split('.');
    let name = parts.next().unwrap_or("").trim();
    if name.is_empty() {
        return Err(format!("bus '{v}' has no name"));
    }
    for n in parts {
        if n.trim().parse::<u32>().map_or(true, |k| k > 1000) {
            return Err(format!("bus '{v}': node '{n}' is not a node number"));
        }
    }
    Ok(v.to_ascii_lowercase())
}

fn num(p: &Param) -> Result<f64, String> {
    lex::number(&p.value)
}

fn int(p: &Param) -> Result<usize, String> {
    let x = num(p)?;
    if x < 0.0 || x.fract() != 0.0 || x > 1e6 {
        return Err(format!("'{}' is not a whole number", p.value));
    }
    Ok(x as usize)
}

fn positive_int(p: &Param) -> Result<usize, String> {
    let n = int(p)?;
    if n == 0 {
        return Err("must be at least 1".into());
    }
    Ok(n)
}

/// Property lookup as OpenDSS does it: exact name, else the first property
/// (in the class's declaration order) that starts with the given text.
pub fn resolve(name: &str, props: &[&'static str]) -> Option<&'static str> {
    let n = name.to_ascii_lowercase();
    if let Some(p) = props.iter().find(|p| **p == n) {
        return Some(p);
    }
    props.iter().find(|p| p.starts_with(&n)).copied()
}

pub const VSOURCE_PROPS: &[&str] = &[
    "bus1",
    "basekv",
    "pu",
    "angle",
    "frequency",
    "phases",
    "mvasc3",
    "mvasc1",
    "x1r1",
    "x0r0",
    "isc3",
    "isc1",
    "r1",
    "x1",
    "r0",
    "x0",
    "scantype",
    "sequence",
    "bus2",
    "basemva",
    "like",
];

#[derive(Debug, Clone)]
pub struct Vsource {
    pub name: String,
    pub bus1: String,
    pub bus2: Option<String>,
    pub basekv: f64,
    pub pu: f64,
    pub angle: f64,
    pub phases: usize,
    pub mvasc3: f64,
    pub mvasc1: f64,
    pub x1r1: f64,
    pub x0r0: f64,
    pub isc3: f64,
    pub isc1: f64,
    pub r1: f64,
    pub x1: f64,
    pub r0: f64,
    pub x0: f64,
    pub zspec: u8,
}

impl Vsource {
    pub fn new(name: &str) -> Vsource {
        Vsource {
            name: name.to_string(),
            bus1: "sourcebus".into(),
            bus2: None,
            basekv: 115.0,
            pu: 1.0,
            angle: 0.0,
            phases: 3,
            mvasc3: 2000.0,
            mvasc1: 2100.0,
            x1r1: 4.0,
            x0r0: 3.0,
            isc3: 10000.0,
            isc1: 10540.0,
            r1: 1.65,
            x1: 6.6,
            r0: 1.9,
            x0: 5.7,
            zspec: 1,
        }
    }

    pub fn set(&mut self, prop: &str, p: &Param, base_freq: f64) -> Result<(), String> {
        match prop {
            "bus1" => self.bus1 = bus(&p.value)?,
            "bus2" => self.bus2 = Some(bus(&p.value)?),
            "basekv" => self.basekv = num(p)?,
            "pu" => self.pu = num(p)?,
            "angle" => self.angle = num(p)?,
            "frequency" => {
                if (num(p)? - base_freq).abs() > 1e-9 {
                    return Err("only the base frequency is supported".into());
                }
            }
            "phases" => self.phases = positive_int(p)?,
            "mvasc3" => (self.mvasc3, self.zspec) = (num(p)?, 1),
            "mvasc1" => (self.mvasc1, self.zspec) = (num(p)?, 1),
            "x1r1" => self.x1r1 = num(p)?,
            "x0r0" => self.x0r0 = num(p)?,
            "isc3" => (self.isc3, self.zspec) = (num(p)?, 2),
            "isc1" => (self.isc1, self.zspec) = (num(p)?, 2),
            "r1" => (self.r1, self.zspec) = (num(p)?, 3),
            "x1" => (self.x1, self.zspec) = (num(p)?, 3),
            "r0" => (self.r0, self.zspec) = (num(p)?, 3),
            "x0" => (self.x0, self.zspec) = (num(p)?, 3),
            "scantype" | "sequence" => {
                if !p.value.to_ascii_lowercase().starts_with("pos") {
                    return Err("only positive sequence sources are supported".into());
                }
            }
            "basemva" => {
                num(p)?;
            }
            _ => return Err("unsupported property".into()),
        }
        Ok(())
    }

    /// Phase impedance matrix (ohms) as Vsource.RecalcElementData computes it.
    pub fn z_matrix(&self) -> Result<Vec<C>, String> {
        let n = self.phases;
        let factor = if n == 1 { 1.0 } else { 3f64.sqrt() };
        let kv = self.basekv;
        let (rs, xs, rm, xm);
        match self.zspec {
            1 | 2 => {
                let (mvasc3, mvasc1) = if self.zspec == 1 { (self.mvasc3, self.mvasc1) } else { (3f64.sqrt() * kv * self.isc3 / 1000.0, factor * kv * self.isc1 / 1000.0) };
                let x1 = kv * kv / mvasc3 / (1.0 + 1.0 / (self.x1r1 * self.x1r1)).sqrt();
                let r1 = x1 / self.x1r1;
                let isc1 = mvasc1 * 1000.0 / (factor * kv);
                let a = 1.0 + self.x0r0 * self.x0r0;
                let b = 4.0 * (r1 + x1 * self.x0r0);
                let c = 4.0 * (r1 * r1 + x1 * x1) - (3.0 * kv * 1000.0 / factor / isc1).powi(2);
                let r0 = quad_solver(a, b, c);
                if !r0.is_finite() {
                    return Err("cannot compute a real R0 from MVAsc1/MVAsc3".into());
                }
                let x0 = r0 * self.x0r0;
                xs = (2.0 * x1 + x0) / 3.0;
                rs = (2.0 * r1 + r0) / 3.0;
                rm = (r0 - r1) / 3.0;
                xm = (x0 - x1) / 3.0;
            }
            _ => {
                if self.r1 == 0.0 && self.x1 == 0.0 {
                    return Err("Z1 (R1 + jX1) cannot be zero".into());
                }
                let (r0, x0) = if n == 1 { (self.r1, self.x1) } else { (self.r0, self.x0) };
                rs = (2.0 * self.r1 + r0) / 3.0;
                xs = (2.0 * self.x1 + x0) / 3.0;
                rm = (r0 - self.r1) / 3.0;
                xm = xs - self.x1;
            }
        }
        let mut z = vec![C::new(rm, xm); n * n];
        for i in 0..n {
            z[i * n + i] = C::new(rs, xs);
        }
        Ok(z)
    }

    /// Source EMF of each phase (volts, to neutral).
    pub fn emf(&self) -> Vec<C> {
        let n = self.phases;
        let vmag = if n == 1 { self.basekv * self.pu * 1000.0 } else { self.basekv * self.pu * 1000.0 / 2.0 / (std::f64::consts::PI / n as f64).sin() };
        (0..n).map(|i| C::from_polar(vmag, (360.0 + self.angle - i as f64 * 360.0 / n as f64).to_radians())).collect()
    }
}

fn quad_solver(a: f64, b: f64, c: f64) -> f64 {
    if a == 0.0 {
        return if b != 0.0 { -c / b } else { 0.0 };
    }
    let mid = (b * b - 4.0 * a * c).sqrt();
    let a1 = (-b + mid) / (2.0 * a);
    let a2 = (-b - mid) / (2.0 * a);
    a1.max(a2)
}

pub const LINECODE_PROPS: &[&str] = &[
    "nphases",
    "r1",
    "x1",
    "r0",
    "x0",
    "c1",
    "c0",
    "units",
    "rmatrix",
    "xmatrix",
    "cmatrix",
    "basefreq",
    "normamps",
    "emergamps",
    "faultrate",
    "pctperm",
    "repair",
    "kron",
    "rg",
    "xg",
    "rho",
    "neutral",
    "like",
];

#[derive(Debug, Clone)]
pub struct LineCode {
    pub name: String,
    pub nphases: usize,
    pub r1: f64,
    pub x1: f64,
    pub r0: f64,
    pub x0: f64,
    pub c1: f64,
    pub c0: f64,
    pub units: Units,
    pub sym: bool,
    /// Series impedance per unit length, row-major n×n.
    pub z: Vec<C>,
    /// Shunt admittance per unit length (imaginary, siemens).
    pub yc: Vec<C>,
    pub neutral: usize,
    pub base_freq: f64,
}

fn sym_matrices(n: usize, r1: f64, x1: f64, r0: f64, x0: f64, c1: f64, c0: f64, f: f64) -> (Vec<C>, Vec<C>) {
    let third = 1.0 / 3.0;
    let zs = (C::new(r1, x1) * 2.0 + C::new(r0, x0)) * third;
    let zm = (C::new(r0, x0) - C::new(r1, x1)) * third;
    let w = 2.0 * std::f64::consts::PI * f;
    let (yc1, yc0) = (w * c1, w * c0);
    let ys = (C::new(0.0, yc1) * 2.0 + C::new(0.0, yc0)) * third;
    let ym = (C::new(0.0, yc0) - C::new(0.0, yc1)) * third;
    let mut z = vec![zm; n * n];
    let mut y = vec![ym; n * n];
    for i in 0..n {
        z[i * n + i] = zs;
        y[i * n + i] = ys;
    }
    (z, y)
}

impl LineCode {
    pub fn new(name: &str, base_freq: f64) -> LineCode {
        let mut lc = LineCode {
            name: name.into(),
            nphases: 3,
            r1: 0.058,
            x1: 0.1206,
            r0: 0.1784,
            x0: 0.4047,
            c1: 3.4e-9,
            c0: 1.6e-9,
            units: Units::None,
            sym: true,
            z: vec![],
            yc: vec![],
            neutral: 3,
            base_freq,
        };
        lc.calc_from_sym();
        lc
    }

    fn calc_from_sym(&mut self) {
        let (z, y) = sym_matrices(self.nphases, self.r1, self.x1, self.r0, self.x0, self.c1, self.c0, self.base_freq);
        self.z = z;
        self.yc = y;
    }

    pub fn set(&mut self, prop: &str, p: &Param) -> Result<(), String> {
        let n = self.nphases;
        match prop {
            "nphases" => {
                let v = positive_int(p)?;
                if v != self.nphases {
                    self.nphases = v;
                    self.neutral = v;
                    self.calc_from_sym();
                }
                self.sym = true;
            }
            "r1" => (self.r1, self.sym) = (num(p)?, true),
            "x1" => (self.x1, self.sym) = (num(p)?, true),
            "r0" => (self.r0, self.sym) = (num(p)?, true),
            "x0" => (self.x0, self.sym) = (num(p)?, true),
            "c1" => (self.c1, self.sym) = (num(p)? * 1e-9, true),
            "c0" => self.c0 = num(p)? * 1e-9,
            "units" => self.units = Units::parse(&p.value)?,
            "rmatrix" | "xmatrix" => {
                let m = lex::sym_matrix(&p.value, n)?;
                for (k, v) in m.into_iter().enumerate() {
                    if prop == "rmatrix" {
                        self.z[k].re = v;
                    } else {
                        self.z[k].im = v;
                    }
                }
                self.sym = false;
            }
            "cmatrix" => {
                let m = lex::sym_matrix(&p.value, n)?;
                let w = 2.0 * std::f64::consts::PI * self.base_freq * 1e-9;
                for (k, v) in m.into_iter().enumerate() {
                    self.yc[k] = C::new(0.0, v * w);
                }
                self.sym = false;
            }
            "basefreq" => {
                let f = num(p)?;
                if f <= 0.0 {
                    return Err("must be positive".into());
                }
                self.base_freq = f;
            }
            "normamps" | "emergamps" | "faultrate" | "pctperm" | "repair" => {
                num(p)?;
            }
            "neutral" => {
                let k = int(p)?;
                if k > self.nphases {
                    return Err(format!("neutral conductor {k} > nphases {}", self.nphases));
                }
                self.neutral = k;
            }
            "kron" => {
                if lex::boolean(&p.value)? {
                    self.kron()?;
                }
            }
            _ => return Err("unsupported property".into()),
        }
        Ok(())
    }

    /// Eliminates the neutral conductor (Vn = 0) from Z and from C.
    fn kron(&mut self) -> Result<(), String> {
        if self.sym || self.neutral == 0 {
            return Ok(());
        }
        let n = self.nphases;
        if n <= 1 {
            return Err("cannot Kron-reduce a 1-phase line code".into());
        }
        let k = self.neutral - 1;
        let reduce = |m: &[C]| -> Result<Vec<C>, String> {
            let mkk = m[k * n + k];
            if mkk.norm() == 0.0 {
                return Err("Kron reduction: zero diagonal on the neutral".into());
            }
            let mut out = Vec::with_capacity((n - 1) * (n - 1));
            for i in (0..n).filter(|&i| i != k) {
                for j in (0..n).filter(|&j| j != k) {
                    out.push(m[i * n + j] - m[i * n + k] * m[k * n + j] / mkk);
                }
            }
            Ok(out)
        };
        let z = reduce(&self.z)?;
        let p = crate::network::invert(&self.yc, n).ok_or("Kron reduction: C matrix is singular")?;
        let p = reduce(&p)?;
        let yc = crate::network::invert(&p, n - 1).ok_or("Kron reduction: reduced C matrix is singular")?;
        self.z = z;
        self.yc = yc;
        self.nphases = n - 1;
        self.neutral = 0;
        Ok(())
    }
}

pub const LINE_PROPS: &[&str] = &[
    "bus1",
    "bus2",
    "linecode",
    "length",
    "phases",
    "r1",
    "x1",
    "r0",
    "x0",
    "c1",
    "c0",
    "rmatrix",
    "xmatrix",
    "cmatrix",
    "switch",
    "rg",
    "xg",
    "rho",
    "units",
    "normamps",
    "emergamps",
    "faultrate",
    "pctperm",
    "repair",
    "basefreq",
    "enabled",
    "like",
];

#[derive(Debug, Clone)]
pub struct Line {
    pub name: String,
    pub bus1: String,
    pub bus2: String,
    pub nphases: usize,
    pub linecode: Option<String>,
    pub lc_units: Units,
    pub len: f64,
    pub units: Units,
    pub units_convert: f64,
    pub sym: bool,
    pub sym_changed: bool,
    pub cap_specified: bool,
    pub r1: f64,
    pub x1: f64,
    pub r0: f64,
    pub x0: f64,
    pub c1: f64,
    pub c0: f64,
    pub z: Vec<C>,
    pub yc: Vec<C>,
    pub is_switch: bool,
    pub base_freq: f64,
    pub enabled: bool,
}

impl Line {
    pub fn new(name: &str, base_freq: f64) -> Line {
        let mut l = Line {
            name: name.into(),
            bus1: String::new(),
            bus2: String::new(),
            nphases: 3,
            linecode: None,
            lc_units: Units::None,
            len: 1.0,
            units: Units::None,
            units_convert: 1.0,
            sym: true,
            sym_changed: false,
            cap_specified: false,
            r1: 0.058,
            x1: 0.1206,
            r0: 0.1784,
            x0: 0.4047,
            c1: 3.4e-9,
            c0: 1.6e-9,
            z: vec![],
            yc: vec![],
            is_switch: false,
            base_freq,
            enabled: true,
        };
        l.recalc_sym();
        l
    }

    fn recalc_sym(&mut self) {
        if self.nphases == 1 {
            self.r0 = self.r1;
            self.x0 = self.x1;
            self.c0 = self.c1;
        }
        let (z, y) = sym_matrices(self.nphases, self.r1, self.x1, self.r0, self.x0, self.c1, self.c0, self.base_freq);
        self.z = z;
        self.yc = y;
        self.sym_changed = false;
    }

    fn reset_units(&mut self) {
        self.units_convert = 1.0;
        self.units = Units::None;
    }

    fn make_symmetrical(&mut self) {
        self.linecode = None;
        self.reset_units();
        self.sym_changed = true;
        self.sym = true;
    }

    pub fn set(&mut self, prop: &str, p: &Param, code: Option<&LineCode>) -> Result<(), String> {
        match prop {
            "bus1" => self.bus1 = bus(&p.value)?,
            "bus2" => self.bus2 = bus(&p.value)?,
            "linecode" => {
                let key = p.value.to_ascii_lowercase();
                let lc = code.ok_or_else(|| format!("LineCode.{} is not defined", p.value))?;
                self.base_freq = lc.base_freq;
                self.nphases = lc.nphases;
                self.lc_units = lc.units;
                self.units_convert = Units::convert(lc.units, self.units);
                if lc.sym {
                    (self.r1, self.x1, self.r0, self.x0, self.c1, self.c0) = (lc.r1, lc.x1, lc.r0, lc.x0, lc.c1, lc.c0);
                    self.sym = true;
                    self.recalc_sym();
                } else {
                    self.sym = false;
                    self.z = lc.z.clone();
                    self.yc = lc.yc.clone();
                }
                self.linecode = Some(key);
            }
            "length" => {
                let v = num(p)?;
                if v <= 0.0 {
                    return Err("length must be positive".into());
                }
                self.len = v;
            }
            "phases" => {
                let v = positive_int(p)?;
                if v != self.nphases {
                    if !self.sym {
                        return Err(format!("phases={v} contradicts the {}-phase impedance matrix", self.nphases));
                    }
                    self.nphases = v;
                    self.recalc_sym();
                }
            }
            "r1" | "x1" | "r0" | "x0" | "c1" | "c0" => {
                let v = num(p)?;
                match prop {
                    "r1" => self.r1 = v,
                    "x1" => self.x1 = v,
                    "r0" => self.r0 = v,
                    "x0" => self.x0 = v,
                    "c1" => (self.c1, self.cap_specified) = (v * 1e-9, true),
                    _ => (self.c0, self.cap_specified) = (v * 1e-9, true),
                }
                self.make_symmetrical();
            }
            "rmatrix" | "xmatrix" | "cmatrix" => {
                let n = self.nphases;
                let m = lex::sym_matrix(&p.value, n)?;
                if self.sym {
                    self.recalc_sym();
                }
                let w = 2.0 * std::f64::consts::PI * self.base_freq * 1e-9;
                for (k, v) in m.into_iter().enumerate() {
                    match prop {
                        "rmatrix" => self.z[k].re = v,
                        "xmatrix" => self.z[k].im = v,
                        _ => self.yc[k] = C::new(0.0, v * w),
                    }
                }
                if prop == "cmatrix" {
                    self.cap_specified = true;
                }
                self.linecode = None;
                self.sym = false;
                self.reset_units();
            }
            "switch" => {
                self.is_switch = lex::boolean(&p.value)?;
                if self.is_switch {
                    (self.r1, self.x1, self.r0, self.x0) = (1.0, 1.0, 1.0, 1.0);
                    (self.c1, self.c0) = (1.1e-9, 1e-9);
                    self.len = 0.001;
                    self.make_symmetrical();
                }
            }
            "units" => {
                let u = Units::parse(&p.value)?;
                if self.linecode.is_some() {
                    self.units_convert = Units::convert(self.lc_units, u);
                } else {
                    self.units_convert *= Units::convert(self.units, u);
                }
                self.units = u;
            }
            "enabled" => self.enabled = lex::boolean(&p.value)?,
            "basefreq" => self.base_freq = num(p)?,
            "normamps" | "emergamps" | "faultrate" | "pctperm" | "repair" => {
                num(p)?;
            }
            "rg" | "xg" | "rho" => {
                num(p)?;
            }
            _ => return Err("unsupported property".into()),
        }
        Ok(())
    }

    /// Series Z (ohms) and total shunt Y (siemens) of the whole line.
    pub fn finish(&mut self) {
        if self.sym && self.sym_changed {
            if !self.cap_specified {
                let f = Units::convert(Units::Kft, self.units);
                self.c1 /= f;
                self.c0 /= f;
                self.cap_specified = true;
            }
            self.recalc_sym();
        }
    }

    pub fn length_multiplier(&self) -> f64 {
        self.len / self.units_convert
    }
}

pub const LOAD_PROPS: &[&str] = &[
    "phases",
    "bus1",
    "kv",
    "kw",
    "pf",
    "model",
    "yearly",
    "daily",
    "duty",
    "growth",
    "conn",
    "kvar",
    "rneut",
    "xneut",
    "status",
    "class",
    "vminpu",
    "vmaxpu",
    "vminnorm",
    "vminemerg",
    "xfkva",
    "allocationfactor",
    "kva",
    "%mean",
    "%stddev",
    "cvrwatts",
    "cvrvars",
    "kwh",
    "kwhdays",
    "cfactor",
    "cvrcurve",
    "numcust",
    "zipv",
    "%seriesrl",
    "relweight",
    "vlowpu",
    "puxharm",
    "xrharm",
    "spectrum",
    "basefreq",
    "enabled",
    "like",
];

#[derive(Debug, Clone)]
pub struct Load {
    pub name: String,
    pub bus1: String,
    pub nphases: usize,
    pub conn: Conn,
    pub kv: f64,
    pub kw: f64,
    pub kvar: f64,
    pub pf: f64,
    pub spec_kvar: bool,
    pub model: u8,
    pub vminpu: f64,
    pub vmaxpu: f64,
    pub vlowpu: f64,
    pub rneut: f64,
    pub xneut: f64,
    pub cvrwatts: f64,
    pub cvrvars: f64,
    pub enabled: bool,
}

impl Load {
    pub fn new(name: &str) -> Load {
        Load {
            name: name.into(),
            bus1: String::new(),
            nphases: 3,
            conn: Conn::Wye,
            kv: 12.47,
            kw: 10.0,
            kvar: 0.0,
            pf: 0.88,
            spec_kvar: false,
            model: 1,
            vminpu: 0.95,
            vmaxpu: 1.05,
            vlowpu: 0.5,
            rneut: -1.0,
            xneut: 0.0,
            cvrwatts: 1.0,
            cvrvars: 2.0,
            enabled: true,
        }
    }

    pub fn set(&mut self, prop: &str, p: &Param) -> Result<(), String> {
        match prop {
            "phases" => self.nphases = positive_int(p)?,
            "bus1" => self.bus1 = bus(&p.value)?,
            "kv" => {
                let v = num(p)?;
                if v <= 0.0 {
                    return Err("kV must be positive".into());
                }
                self.kv = v;
            }
            "kw" => (self.kw, self.spec_kvar) = (num(p)?, false),
            "kvar" => (self.kvar, self.spec_kvar) = (num(p)?, true),
            "pf" => {
                let v = num(p)?;
                if v == 0.0 || v.abs() > 1.0 {
                    return Err("pf must be in [-1, 1] and not 0".into());
                }
                (self.pf, self.spec_kvar) = (v, false);
            }
            "model" => {
                let m = int(p)?;
                if ![1, 2, 4, 5].contains(&m) {
                    return Err(format!("load model {m} is not supported (1, 2, 4 and 5 are)"));
                }
                self.model = m as u8;
            }
            "conn" => self.conn = conn(&p.value)?,
            "rneut" => self.rneut = num(p)?,
            "xneut" => self.xneut = num(p)?,
            "status" => {
                if !p.value.to_ascii_lowercase().starts_with('v') {
                    return Err("only status=variable is supported".into());
                }
            }
            "vminpu" => self.vminpu = num(p)?,
            "vmaxpu" => self.vmaxpu = num(p)?,
            "vlowpu" => self.vlowpu = num(p)?,
            "cvrwatts" => self.cvrwatts = num(p)?,
            "cvrvars" => self.cvrvars = num(p)?,
            "class" | "numcust" | "relweight" => {
                num(p)?;
            }
            "enabled" => self.enabled = lex::boolean(&p.value)?,
            _ => return Err("unsupported property".into()),
        }
        Ok(())
    }

    pub fn kvar_base(&self) -> f64 {
        if self.spec_kvar {
            self.kvar
        } else {
            let q = self.kw * (1.0 / (self.pf * self.pf) - 1.0).sqrt();
            if self.pf < 0.0 {
                -q
            } else {
                q
            }
        }
    }

    /// Voltage across one phase of the load at 1 p.u. (volts).
    pub fn vbase(&self) -> f64 {
        match (self.conn, self.nphases) {
            (Conn::Delta, _) => self.kv * 1000.0,
            (Conn::Wye, 2 | 3) => self.kv * 1000.0 / 3f64.sqrt(),
            _ => self.kv * 1000.0,
        }
    }

    pub fn nconds(&self) -> usize {
        match (self.conn, self.nphases) {
            (Conn::Wye, n) => n + 1,
            (Conn::Delta, 1 | 2) => self.nphases + 1,
            (Conn::Delta, n) => n,
        }
    }
}

#[derive(Debug, Clone)]
pub struct Winding {
    pub bus: String,
    pub conn: Conn,
    pub kv: f64,
    pub kva: f64,
    pub tap: f64,
    pub rpu: f64,
    pub rneut: f64,
    pub xneut: f64,
    pub maxtap: f64,
    pub mintap: f64,
    pub numtaps: usize,
}

impl Winding {
    fn new() -> Winding {
        Winding { bus: String::new(), conn: Conn::Wye, kv: 12.47, kva: 1000.0, tap: 1.0, rpu: 0.002, rneut: -1.0, xneut: 0.0, maxtap: 1.1, mintap: 0.9, numtaps: 32 }
    }
    pub fn tap_increment(&self) -> f64 {
        if self.numtaps > 0 {
            (self.maxtap - self.mintap) / self.numtaps as f64
        } else {
            0.0
        }
    }
}

pub const TRANSFORMER_PROPS: &[&str] = &[
    "phases",
    "windings",
    "wdg",
    "bus",
    "conn",
    "kv",
    "kva",
    "tap",
    "%r",
    "rneut",
    "xneut",
    "buses",
    "conns",
    "kvs",
    "kvas",
    "taps",
    "xhl",
    "xht",
    "xlt",
    "xscarray",
    "thermal",
    "n",
    "m",
    "flrise",
    "hsrise",
    "%loadloss",
    "%noloadloss",
    "normhkva",
    "emerghkva",
    "sub",
    "maxtap",
    "mintap",
    "numtaps",
    "subname",
    "%imag",
    "ppm_antifloat",
    "%rs",
    "bank",
    "xfmrcode",
    "xrconst",
    "x12",
    "x13",
    "x23",
    "leadlag",
    "wdgcurrents",
    "core",
    "rdcohms",
    "seasons",
    "ratings",
    "normamps",
    "emergamps",
    "faultrate",
    "pctperm",
    "repair",
    "basefreq",
    "enabled",
    "like",
];

#[derive(Debug, Clone)]
pub struct Transformer {
    pub name: String,
    pub nphases: usize,
    pub windings: Vec<Winding>,
    pub active: usize,
    pub xhl: f64,
    pub xht: f64,
    pub xlt: f64,
    pub xsc: Vec<f64>,
    pub pct_noloadloss: f64,
    pub pct_imag: f64,
    pub ppm: f64,
    pub hv_leads_lv: bool,
    pub enabled: bool,
}

impl Transformer {
    pub fn new(name: &str) -> Transformer {
        Transformer {
            name: name.into(),
            nphases: 3,
            windings: vec![Winding::new(), Winding::new()],
            active: 0,
            xhl: 0.07,
            xht: 0.35,
            xlt: 0.30,
            xsc: vec![0.07],
            pct_noloadloss: 0.0,
            pct_imag: 0.0,
            ppm: 1e-6,
            hv_leads_lv: false,
            enabled: true,
        }
    }

    fn each<F: FnMut(&mut Winding, &str) -> Result<(), String>>(&mut self, p: &Param, mut f: F) -> Result<(), String> {
        let w = lex::words(&p.value);
        if w.len() > self.windings.len() {
            return Err(format!("{} values for {} windings", w.len(), self.windings.len()));
        }
        for (i, v) in w.iter().enumerate() {
            f(&mut self.windings[i], v)?;
        }
        Ok(())
    }

    pub fn set(&mut self, prop: &str, p: &Param) -> Result<(), String> {
        let a = self.active;
        let nw = self.windings.len();
        match prop {
            "phases" => self.nphases = positive_int(p)?,
            "windings" => {
                let n = int(p)?;
                if n < 2 {
                    return Err("a transformer needs at least 2 windings".into());
                }
                if n != nw {
                    self.windings = (0..n).map(|_| Winding::new()).collect();
                    let m = n * (n - 1) / 2;
                    self.xsc.resize(m, 0.30);
                }
            }
            "wdg" => {
                let w = positive_int(p)?;
                if w > nw {
                    return Err(format!("winding {w} > windings={nw}"));
                }
                self.active = w - 1;
            }
            "bus" => self.windings[a].bus = bus(&p.value)?,
            "conn" => self.windings[a].conn = conn(&p.value)?,
            "kv" => self.windings[a].kv = num(p)?,
            "kva" => {
                let v = num(p)?;
                self.windings[a].kva = v;
                if a == 0 {
                    for w in &mut self.windings {
                        w.kva = v;
                    }
                } else if nw == 2 {
                    self.windings[0].kva = v;
                }
            }
            "tap" => self.windings[a].tap = num(p)?,
            "%r" => self.windings[a].rpu = num(p)? / 100.0,
            "rneut" => self.windings[a].rneut = num(p)?,
            "xneut" => self.windings[a].xneut = num(p)?,
            "buses" => self.each(p, |w, v| {
                w.bus = bus(v)?;
                Ok(())
            })?,
            "conns" => self.each(p, |w, v| {
                w.conn = conn(v)?;
                Ok(())
            })?,
            "kvs" => self.each(p, |w, v| {
                w.kv = lex::number(v)?;
                Ok(())
            })?,
            "kvas" => self.each(p, |w, v| {
                w.kva = lex::number(v)?;
                Ok(())
            })?,
            "taps" => self.each(p, |w, v| {
                w.tap = lex::number(v)?;
                Ok(())
            })?,
            "%rs" => self.each(p, |w, v| {
                w.rpu = lex::number(v)? / 100.0;
                Ok(())
            })?,
            "xhl" | "x12" => {
                self.xhl = num(p)? / 100.0;
                self.xsc[0] = self.xhl;
            }
            "xht" | "x13" => {
                self.xht = num(p)? / 100.0;
                if self.xsc.len() > 1 {
                    self.xsc[1] = self.xht;
                }
            }
            "xlt" | "x23" => {
                self.xlt = num(p)? / 100.0;
                if self.xsc.len() > 2 {
                    self.xsc[2] = self.xlt;
                }
            }
            "xscarray" => {
                let v = lex::array(&p.value)?;
                if v.len() != self.xsc.len() {
                    return Err(format!("{} values, want {}", v.len(), self.xsc.len()));
                }
                self.xsc = v.iter().map(|x| x / 100.0).collect();
            }
            "%loadloss" => {
                let r = num(p)? / 200.0;
                self.windings[0].rpu = r;
                self.windings[1].rpu = r;
            }
            "%noloadloss" => self.pct_noloadloss = num(p)?,
            "%imag" => self.pct_imag = num(p)?,
            "ppm_antifloat" => self.ppm = num(p)? * 1e-6,
            "maxtap" => self.windings[a].maxtap = num(p)?,
            "mintap" => self.windings[a].mintap = num(p)?,
            "numtaps" => self.windings[a].numtaps = int(p)?,
            "leadlag" => {
                let v = p.value.to_ascii_lowercase();
                self.hv_leads_lv = match v.as_str() {
                    "lead" | "euro" => true,
                    "lag" | "ansi" => false,
                    _ => return Err(format!("'{}' is not lead/lag", p.value)),
                }
            }
            "bank" | "subname" => {}
            "sub" | "xrconst" => {
                if prop == "xrconst" && lex::boolean(&p.value)? {
                    return Err("XRConst=yes only matters off the base frequency; not supported".into());
                }
                lex::boolean(&p.value)?;
            }
            "normhkva" | "emerghkva" | "normamps" | "emergamps" | "faultrate" | "pctperm" | "repair" => {
                num(p)?;
            }
            "enabled" => self.enabled = lex::boolean(&p.value)?,
            _ => return Err("unsupported property".into()),
        }
        Ok(())
    }

    /// +1: delta winding phase i spans conductors i and i+1; -1: i and i-1.
    pub fn delta_direction(&self) -> i32 {
        let (w1, w2) = (&self.windings[0], &self.windings[1]);
        if w1.conn == w2.conn {
            return 1;
        }
        let hv = if w1.kv >= w2.kv { w1 } else { w2 };
        match (hv.conn, self.hv_leads_lv) {
            (Conn::Wye, true) | (Conn::Delta, false) => -1,
            _ => 1,
        }
    }

    pub fn rotate(&self, i: usize) -> usize {
        // i is 1-based
        let n = self.nphases as i32;
        let mut r = i as i32 + self.delta_direction();
        if n > 2 {
            if r > n {
                r = 1;
            }
            if r < 1 {
                r = n;
            }
        } else if r < 1 {
            r = 3;
        }
        r as usize
    }

    pub fn vbase(&self, w: usize) -> f64 {
        let wd = &self.windings[w];
        match (wd.conn, self.nphases) {
            (Conn::Wye, 2 | 3) => wd.kv * 1000.0 / 3f64.sqrt(),
            _ => wd.kv * 1000.0,
        }
    }
}

pub const CAPACITOR_PROPS: &[&str] = &[
    "bus1",
    "bus2",
    "phases",
    "kvar",
    "kv",
    "conn",
    "cmatrix",
    "cuf",
    "r",
    "xl",
    "harm",
    "numsteps",
    "states",
    "normamps",
    "emergamps",
    "faultrate",
    "pctperm",
    "repair",
    "basefreq",
    "enabled",
    "like",
];

#[derive(Debug, Clone)]
pub struct Capacitor {
    pub name: String,
    pub bus1: String,
    pub bus2: Option<String>,
    pub nphases: usize,
    pub kvar: f64,
    pub kv: f64,
    pub conn: Conn,
    pub enabled: bool,
}

impl Capacitor {
    pub fn new(name: &str) -> Capacitor {
        Capacitor { name: name.into(), bus1: String::new(), bus2: None, nphases: 3, kvar: 1200.0, kv: 12.47, conn: Conn::Wye, enabled: true }
    }

    pub fn set(&mut self, prop: &str, p: &Param) -> Result<(), String> {
        match prop {
            "bus1" => self.bus1 = bus(&p.value)?,
            "bus2" => self.bus2 = Some(bus(&p.value)?),
            "phases" => self.nphases = positive_int(p)?,
            "kvar" => {
                let v = lex::array(&p.value)?;
                if v.len() != 1 {
                    return Err("capacitor steps (several kvar values) are not supported".into());
                }
                self.kvar = v[0];
            }
            "kv" => self.kv = num(p)?,
            "conn" => self.conn = conn(&p.value)?,
            "numsteps" => {
                if int(p)? != 1 {
                    return Err("only one capacitor step is supported".into());
                }
            }
            "normamps" | "emergamps" | "faultrate" | "pctperm" | "repair" => {
                num(p)?;
            }
            "enabled" => self.enabled = lex::boolean(&p.value)?,
            _ => return Err("unsupported property".into()),
        }
        Ok(())
    }

    /// Admittance of one phase (siemens).
    pub fn y_phase(&self) -> C {
        let phase_kv = match (self.conn, self.nphases) {
            (Conn::Delta, _) => self.kv,
            (Conn::Wye, 2 | 3) => self.kv / 3f64.sqrt(),
            _ => self.kv,
        };
        C::new(0.0, self.kvar / self.nphases as f64 / (phase_kv * phase_kv * 1000.0))
    }
}

pub const REGCONTROL_PROPS: &[&str] = &[
    "transformer",
    "winding",
    "vreg",
    "band",
    "ptratio",
    "ctprim",
    "r",
    "x",
    "bus",
    "delay",
    "reversible",
    "revvreg",
    "revband",
    "revr",
    "revx",
    "tapdelay",
    "debugtrace",
    "maxtapchange",
    "inversetime",
    "tapwinding",
    "vlimit",
    "ptphase",
    "revthreshold",
    "revdelay",
    "revneutral",
    "eventlog",
    "remoteptratio",
    "tapnum",
    "reset",
    "ldc_z",
    "rev_z",
    "cogen",
    "basefreq",
    "enabled",
    "like",
];

#[derive(Debug, Clone)]
pub struct RegControl {
    pub name: String,
    pub transformer: String,
    pub winding: usize,
    pub tap_winding: usize,
    pub vreg: f64,
    pub band: f64,
    pub ptratio: f64,
    pub ctprim: f64,
    pub r: f64,
    pub x: f64,
    pub delay: f64,
    pub max_tap_change: usize,
    pub ptphase: usize,
    pub enabled: bool,
}

impl RegControl {
    pub fn new(name: &str) -> RegControl {
        RegControl {
            name: name.into(),
            transformer: String::new(),
            winding: 1,
            tap_winding: 1,
            vreg: 120.0,
            band: 3.0,
            ptratio: 60.0,
            ctprim: 300.0,
            r: 0.0,
            x: 0.0,
            delay: 15.0,
            max_tap_change: 16,
            ptphase: 1,
            enabled: true,
        }
    }

    pub fn set(&mut self, prop: &str, p: &Param) -> Result<(), String> {
        match prop {
            "transformer" => self.transformer = p.value.to_ascii_lowercase(),
            "winding" => {
                self.winding = positive_int(p)?;
                self.tap_winding = self.winding;
            }
            "tapwinding" => self.tap_winding = positive_int(p)?,
            "vreg" => self.vreg = num(p)?,
            "band" => self.band = num(p)?,
            "ptratio" => self.ptratio = num(p)?,
            "ctprim" => self.ctprim = num(p)?,
            "r" => self.r = num(p)?,
            "x" => self.x = num(p)?,
            "delay" => self.delay = num(p)?,
            "tapdelay" => {
                num(p)?;
            }
            "maxtapchange" => self.max_tap_change = int(p)?,
            "ptphase" => {
                let v = p.value.to_ascii_lowercase();
                if v.starts_with("max") || v.starts_with("min") {
                    return Err("PTphase=max/min is not supported".into());
                }
                self.ptphase = positive_int(p)?;
            }
            "reversible" => {
                if lex::boolean(&p.value)? {
                    return Err("reversible regulators are not supported".into());
                }
            }
            "enabled" => self.enabled = lex::boolean(&p.value)?,
            _ => return Err("unsupported property".into()),
        }
        Ok(())
    }
}
