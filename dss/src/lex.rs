//! Tokens of one OpenDSS statement: `name=value` pairs, quoted arrays and
//! in-line RPN arithmetic, as OpenDSS's own parser splits them.

/// One parameter of a statement; `name` is `None` for a positional value.
#[derive(Debug, Clone, PartialEq)]
pub struct Param {
    pub name: Option<String>,
    pub value: String,
    /// The value was wrapped in quotes or brackets (so may be an array or RPN).
    pub quoted: bool,
}

/// Drops `!` and `//` comments that are outside quotes.
pub fn strip_comment(line: &str) -> &str {
    let b = line.as_bytes();
    let mut close: Option<u8> = None;
    let mut i = 0;
    while i < b.len() {
        let c = b[i];
        match close {
            Some(q) if c == q => close = None,
            Some(_) => {}
            None => match c {
                b'"' => close = Some(b'"'),
                b'\'' => close = Some(b'\''),
                b'(' => close = Some(b')'),
                b'[' => close = Some(b']'),
                b'{' => close = Some(b'}'),
                b'!' => return &line[..i],
                b'/' if i + 1 < b.len() && b[i + 1] == b'/' => return &line[..i],
                _ => {}
            },
        }
        i += 1;
    }
    line
}

fn closing(c: char) -> Option<char> {
    match c {
        '"' => Some('"'),
        '\'' => Some('\''),
        '(' => Some(')'),
        '[' => Some(']'),
        '{' => Some('}'),
        _ => None,
    }
}

/// Splits a statement into parameters. Errors name the unbalanced quote.
pub fn params(s: &str) -> Result<Vec<Param>, String> {
    let chars: Vec<char> = s.chars().collect();
    let mut i = 0;
    let mut out = Vec::new();
    let skip_ws = |i: &mut usize| {
        while *i < chars.len() && (chars[*i].is_whitespace()) {
            *i += 1;
        }
    };
    let read = |i: &mut usize, stop_at_eq: bool| -> Result<(String, bool), String> {
        if let Some(close) = closing(chars[*i]) {
            let open = chars[*i];
            let start = *i + 1;
            let mut j = start;
            while j < chars.len() && chars[j] != close {
                j += 1;
            }
            if j >= chars.len() {
                return Err(format!("unbalanced {open} (no closing {close})"));
            }
            *i = j + 1;
            Ok((chars[start..j].iter().collect(), true))
        } else {
            let start = *i;
            while *i < chars.len() && !chars[*i].is_whitespace() && chars[*i] != ',' && !(stop_at_eq && chars[*i] == '=') {
                *i += 1;
            }
            Ok((chars[start..*i].iter().collect(), false))
        }
    };
    loop {
        while i < chars.len() && (chars[i].is_whitespace() || chars[i] == ',') {
            i += 1;
        }
        if i >= chars.len() {
            break;
        }
        if chars[i] == '=' {
            return Err("'=' without a property name".into());
        }
        let (tok, quoted) = read(&mut i, true)?;
        let mut j = i;
        skip_ws(&mut j);
        if !quoted && j < chars.len() && chars[j] == '=' {
            j += 1;
            skip_ws(&mut j);
            i = j;
            if i >= chars.len() {
                return Err(format!("property {tok} has no value"));
            }
            let (value, quoted) = read(&mut i, false)?;
            out.push(Param { name: Some(tok), value, quoted });
        } else {
            out.push(Param { name: None, value: tok, quoted });
        }
    }
    Ok(out)
}

/// A number, or an RPN expression such as `(0.00625 7 * 1 +)`.
pub fn number(v: &str) -> Result<f64, String> {
    let t = v.trim();
    if let Ok(x) = t.parse::<f64>() {
        if x.is_finite() {
            return Ok(x);
        }
    }
    let mut stack: Vec<f64> = Vec::new();
    let words: Vec<&str> = t.split_whitespace().collect();
    if words.len() < 2 {
        return Err(format!("'{v}' is not a number"));
    }
    for w in words {
        if let Ok(x) = w.parse::<f64>() {
            stack.push(x);
            continue;
        }
        let unary = matches!(w.to_ascii_lowercase().as_str(), "sqrt" | "sqr" | "inv");
        if unary {
            let a = stack.pop().ok_or_else(|| format!("RPN '{v}': {w} needs an operand"))?;
            stack.push(match w.to_ascii_lowercase().as_str() {
                "sqrt" => a.sqrt(),
                "sqr" => a * a,
                _ => 1.0 / a,
            });
            continue;
        }
        let b = stack.pop();
        let a = stack.pop();
        let (Some(a), Some(b)) = (a, b) else {
            return Err(format!("RPN '{v}': '{w}' is not a number or needs two operands"));
        };
        stack.push(match w {
            "+" => a + b,
            "-" => a - b,
            "*" => a * b,
            "/" => a / b,
            "^" => a.powf(b),
            _ => return Err(format!("RPN '{v}': unknown operator '{w}'")),
        });
    }
    match stack.as_slice() {
        [x] if x.is_finite() => Ok(*x),
        _ => Err(format!("RPN '{v}' does not reduce to one finite number")),
    }
}

/// Numbers of an array value; `|` separates matrix rows and is returned as NaN.
pub fn array_with_rows(v: &str) -> Result<Vec<f64>, String> {
    let mut out = Vec::new();
    for part in v.split(['|']).enumerate() {
        if part.0 > 0 {
            out.push(f64::NAN);
        }
        for w in part.1.split(|c: char| c.is_whitespace() || c == ',') {
            if w.is_empty() {
                continue;
            }
            out.push(number(w)?);
        }
    }
    Ok(out)
}

/// Numbers of an array value (no row separators allowed).
pub fn array(v: &str) -> Result<Vec<f64>, String> {
    let a = array_with_rows(v)?;
    if a.iter().any(|x| x.is_nan()) {
        return Err(format!("'{v}': '|' is only allowed in matrices"));
    }
    Ok(a)
}

/// Words of an array value such as `[650.1 RG60.1]` or `'wye wye'`.
pub fn words(v: &str) -> Vec<String> {
    v.split(|c: char| c.is_whitespace() || c == ',').filter(|w| !w.is_empty()).map(|w| w.to_string()).collect()
}

/// OpenDSS booleans: anything starting with y/t is true, n/f false.
pub fn boolean(v: &str) -> Result<bool, String> {
    match v.trim().chars().next().map(|c| c.to_ascii_lowercase()) {
        Some('y') | Some('t') => Ok(true),
        Some('n') | Some('f') => Ok(false),
        _ => Err(format!("'{v}' is not yes/no")),
    }
}

/// A symmetric matrix given as its lower triangle (rows split by `|`) or in full.
pub fn sym_matrix(v: &str, n: usize) -> Result<Vec<f64>, String> {
    let a = array_with_rows(v)?;
    let rows: Vec<Vec<f64>> = a.split(|x| x.is_nan()).map(|r| r.to_vec()).collect();
    let mut m = vec![0.0; n * n];
    let lower = rows.len() == n && rows.iter().enumerate().all(|(i, r)| r.len() == i + 1);
    let full = rows.len() == n && rows.iter().all(|r| r.len() == n);
    let flat_lower = rows.len() == 1 && rows[0].len() == n * (n + 1) / 2 && n > 1;
    if lower {
        for (i, r) in rows.iter().enumerate() {
            for (j, x) in r.iter().enumerate() {
                m[i * n + j] = *x;
                m[j * n + i] = *x;
            }
        }
    } else if full {
        for i in 0..n {
            for j in 0..n {
                if (rows[i][j] - rows[j][i]).abs() > 1e-9 * (1.0 + rows[i][j].abs()) {
                    return Err(format!("matrix is not symmetric at ({}, {})", i + 1, j + 1));
                }
                m[i * n + j] = rows[i][j];
            }
        }
    } else if flat_lower {
        let mut k = 0;
        for i in 0..n {
            for j in 0..=i {
                m[i * n + j] = rows[0][k];
                m[j * n + i] = rows[0][k];
                k += 1;
            }
        }
    } else {
        let counts: Vec<usize> = rows.iter().map(|r| r.len()).collect();
        return Err(format!("matrix does not fit {n} phases: rows of {counts:?} values (want a lower triangle 1..{n} or {n} full rows)"));
    }
    Ok(m)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn splits_names_values_and_quotes() {
        let p = params("Transformer.Reg1 phases=1 XHL=0.01 kVAs=[1666 1666] conns='wye wye' kV= 24.9").unwrap();
        assert_eq!(p[0].name, None);
        assert_eq!(p[0].value, "Transformer.Reg1");
        assert_eq!(p[3].name.as_deref(), Some("kVAs"));
        assert_eq!(p[3].value, "1666 1666");
        assert_eq!(p[4].value, "wye wye");
        assert_eq!(p[5].value, "24.9");
        let p = params("VoltageBases = [4.16, 0.48]").unwrap();
        assert_eq!(p.len(), 1);
        assert_eq!(words(&p[0].value), vec!["4.16", "0.48"]);
        assert!(params("kvs=[1 2").is_err());
    }

    #[test]
    fn rpn_and_numbers() {
        assert_eq!(number(".85").unwrap(), 0.85);
        assert!((number("0.00625  7  * 1 +").unwrap() - 1.04375).abs() < 1e-15);
        assert!((number("8 1000 /").unwrap() - 0.008).abs() < 1e-18);
        assert!(number("abc").is_err());
        assert!(number("1 +").is_err());
    }

    #[test]
    fn comments_outside_quotes() {
        assert_eq!(strip_comment("New x ! c"), "New x ");
        assert_eq!(strip_comment("a=1 // c"), "a=1 ");
        assert_eq!(strip_comment("a=(1 ! 2) !c"), "a=(1 ! 2) ");
    }

    #[test]
    fn matrices() {
        let m = sym_matrix("0.3465 | 0.1560 0.3375 | 0.1580 0.1535 0.3414", 3).unwrap();
        assert_eq!(m[1], 0.1560);
        assert_eq!(m[3], 0.1560);
        assert_eq!(m[8], 0.3414);
        assert!(sym_matrix("1 | 2 3", 3).is_err());
        assert!(sym_matrix("1 2 | 3 4", 2).is_err());
    }
}
