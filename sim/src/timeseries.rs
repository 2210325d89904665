//! GB hourly market and system series (price, demand, wind, solar), strictly checked.
//!
//! The whole file is read and checked first: sorted, unique, contiguous hourly UTC timestamps;
//! every value a finite number or an empty cell. A window (a period plus the 23-hour price
//! look-ahead) is then cut out of it; inside the window, an isolated empty wind or solar hour is
//! filled by linear interpolation and reported, any other empty cell is refused.

use crate::error::{Result, SimError};
use chrono::{DateTime, Duration, NaiveDate, Utc};
use std::path::Path;

/// One column of the file.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Column {
    Price,
    Load,
    Wind,
    Solar,
}

impl Column {
    pub const ALL: [Column; 4] = [Column::Price, Column::Load, Column::Wind, Column::Solar];
    pub fn header(self) -> &'static str {
        match self {
            Column::Price => "price",
            Column::Load => "load_mw",
            Column::Wind => "wind_mw",
            Column::Solar => "solar_mw",
        }
    }
    /// Only renewable output may be interpolated: a price or a demand hour is not ours to invent.
    fn interpolable(self) -> bool {
        matches!(self, Column::Wind | Column::Solar)
    }
}

/// The whole file, with `None` for empty cells.
#[derive(Debug, Clone)]
pub struct GbSeries {
    pub file: String,
    pub start: DateTime<Utc>,
    /// Shared, so that a scenario's copy (a stressed one, a teaching situation's) does not copy
    /// two years of hours.
    cols: std::sync::Arc<[Vec<Option<f64>>; 4]>,
}

/// A filled cell, reported to the user.
#[derive(Debug, Clone, PartialEq)]
pub struct Filled {
    pub time: DateTime<Utc>,
    /// 1-based line in the CSV file (the header is line 1).
    pub line: usize,
    pub column: &'static str,
    pub value: f64,
}

/// A complete, gap-free slice of hours.
#[derive(Debug, Clone)]
pub struct Window {
    pub start: DateTime<Utc>,
    pub price: Vec<f64>,
    pub load: Vec<f64>,
    pub wind: Vec<f64>,
    pub solar: Vec<f64>,
    pub filled: Vec<Filled>,
}

impl GbSeries {
    pub fn from_file(path: &Path) -> Result<Self> {
        let text = crate::error::read_file(path)?;
        Self::parse(&text, &path.display().to_string())
    }

    pub fn parse(text: &str, file: &str) -> Result<Self> {
        let err = |line: usize, msg: String| SimError::Series { file: file.to_owned(), msg: format!("line {line}: {msg}") };
        let mut rdr = csv::ReaderBuilder::new().has_headers(true).from_reader(text.as_bytes());
        let headers = rdr.headers().map_err(|e| err(1, e.to_string()))?.clone();
        let want = ["utc_timestamp", "price", "load_mw", "wind_mw", "solar_mw"];
        if headers.iter().map(str::trim).collect::<Vec<_>>() != want {
            return Err(err(1, format!("header is '{}', expected '{}'", headers.iter().collect::<Vec<_>>().join(","), want.join(","))));
        }
        let mut start = None;
        let mut prev: Option<DateTime<Utc>> = None;
        let mut cols: [Vec<Option<f64>>; 4] = Default::default();
        for (k, rec) in rdr.records().enumerate() {
            let line = k + 2;
            let rec = rec.map_err(|e| err(line, e.to_string()))?;
            if rec.len() != 5 {
                return Err(err(line, format!("{} fields, expected 5", rec.len())));
            }
            let t: DateTime<Utc> = rec[0].trim().parse().map_err(|_| err(line, format!("timestamp '{}' is not an RFC 3339 UTC time", &rec[0])))?;
            if let Some(p) = prev {
                if t == p {
                    return Err(err(line, format!("duplicate timestamp {t}")));
                }
                if t < p {
                    return Err(err(line, format!("timestamp {t} is earlier than the row before ({p}): the file must be sorted")));
                }
                if t - p != Duration::hours(1) {
                    return Err(err(line, format!("gap: {t} follows {p}; rows must be consecutive hours (leave the value empty for a missing hour)")));
                }
            } else {
                start = Some(t);
            }
            prev = Some(t);
            for (c, col) in Column::ALL.iter().enumerate() {
                let cell = rec[c + 1].trim();
                let v = if cell.is_empty() {
                    None
                } else {
                    let x: f64 = cell.parse().map_err(|_| err(line, format!("{} value '{cell}' is not a number", col.header())))?;
                    if !x.is_finite() {
                        return Err(err(line, format!("{} value '{cell}' is not finite", col.header())));
                    }
                    Some(x)
                };
                cols[c].push(v);
            }
        }
        let start = start.ok_or_else(|| err(2, "no data rows".into()))?;
        Ok(GbSeries { file: file.to_owned(), start, cols: std::sync::Arc::new(cols) })
    }

    pub fn len(&self) -> usize {
        self.cols[0].len()
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    pub fn time(&self, row: usize) -> DateTime<Utc> {
        self.start + Duration::hours(row as i64)
    }

    /// Row index of an hour, if it is in the file.
    pub fn row_of(&self, t: DateTime<Utc>) -> Option<usize> {
        let h = (t - self.start).num_hours();
        (h >= 0 && (h as usize) < self.len() && self.time(h as usize) == t).then_some(h as usize)
    }

    /// Largest value of a column over the whole file: the "peak" the shapes are scaled by.
    pub fn peak(&self, col: Column) -> f64 {
        self.cols[col as usize].iter().flatten().fold(f64::NEG_INFINITY, |a, &b| a.max(b))
    }

    /// `hours` consecutive hours from `start`, gaps filled or refused as described above.
    pub fn window(&self, start: DateTime<Utc>, hours: usize) -> Result<Window> {
        let err = |msg: String| SimError::Series { file: self.file.clone(), msg };
        let r0 = self.row_of(start).ok_or_else(|| err(format!("{start} is not in the file ({} .. {})", self.start, self.time(self.len() - 1))))?;
        if r0 + hours > self.len() {
            return Err(err(format!("{hours} hours from {start} run past the end of the file at {}", self.time(self.len() - 1))));
        }
        let mut filled = Vec::new();
        let mut out: [Vec<f64>; 4] = Default::default();
        for (c, col) in Column::ALL.iter().enumerate() {
            let data = &self.cols[c];
            for r in r0..r0 + hours {
                let v = match data[r] {
                    Some(v) => v,
                    None => {
                        let line = r + 2;
                        let before = r.checked_sub(1).and_then(|i| data[i]);
                        let after = data.get(r + 1).copied().flatten();
                        match (col.interpolable(), before, after) {
                            (true, Some(a), Some(b)) => {
                                let v = 0.5 * (a + b);
                                filled.push(Filled { time: self.time(r), line, column: col.header(), value: v });
                                v
                            }
                            (true, _, _) => {
                                return Err(err(format!(
                                    "line {line}: {} is empty at {} and so is a neighbouring hour; only isolated hours are interpolated",
                                    col.header(),
                                    self.time(r)
                                )))
                            }
                            (false, _, _) => return Err(err(format!("line {line}: {} is empty at {}; missing {} is not filled", col.header(), self.time(r), col.header()))),
                        }
                    }
                };
                out[c].push(v);
            }
        }
        let [price, load, wind, solar] = out;
        Ok(Window { start, price, load, wind, solar, filled })
    }
}

/// Midnight UTC starting a date.
pub fn day_start(date: NaiveDate) -> DateTime<Utc> {
    date.and_hms_opt(0, 0, 0).expect("midnight exists").and_utc()
}

#[cfg(test)]
mod tests {
    use super::*;

    const HEAD: &str = "utc_timestamp,price,load_mw,wind_mw,solar_mw\n";

    fn rows(n: usize) -> String {
        let t0: DateTime<Utc> = "2020-01-01T00:00:00Z".parse().unwrap();
        let mut s = HEAD.to_owned();
        for h in 0..n {
            let t = t0 + Duration::hours(h as i64);
            s += &format!("{},{}.0,{}.0,{}.0,0.0\n", t.format("%Y-%m-%dT%H:%M:%SZ"), 30 + h, 1000 + h, 200 + 2 * h);
        }
        s
    }

    #[test]
    fn isolated_wind_hour_is_interpolated_and_reported() {
        let text = rows(5).replace(",204.0,", ",,");
        let s = GbSeries::parse(&text, "t.csv").unwrap();
        let w = s.window(s.start, 5).unwrap();
        assert_eq!(w.wind[2], 204.0); // the midpoint of 202 and 206
        assert_eq!(w.filled.len(), 1);
        assert_eq!(w.filled[0].line, 4);
    }

    #[test]
    fn two_missing_wind_hours_in_a_row_are_refused() {
        let text = rows(5).replace(",204.0,", ",,").replace(",206.0,", ",,");
        let s = GbSeries::parse(&text, "t.csv").unwrap();
        let e = s.window(s.start, 5).unwrap_err().to_string();
        assert!(e.contains("line 4") && e.contains("wind_mw"), "{e}");
    }

    #[test]
    fn missing_price_is_refused_inside_the_window_only() {
        let text = rows(5).replace("2020-01-01T03:00:00Z,33.0,", "2020-01-01T03:00:00Z,,");
        let s = GbSeries::parse(&text, "t.csv").unwrap();
        assert!(s.window(s.start, 3).is_ok());
        let e = s.window(s.start, 5).unwrap_err().to_string();
        assert!(e.contains("line 5") && e.contains("price"), "{e}");
    }

    #[test]
    fn nan_duplicate_unsorted_and_gap_name_their_line() {
        let base = rows(4);
        let lines: Vec<&str> = base.lines().collect();
        let nan = base.replace("31.0", "NaN");
        let e = GbSeries::parse(&nan, "t.csv").unwrap_err().to_string();
        assert!(e.contains("line 3") && e.contains("not finite"), "{e}");
        let dup = format!("{}\n{}\n{}\n{}\n", lines[0], lines[1], lines[2], lines[2]);
        let e = GbSeries::parse(&dup, "t.csv").unwrap_err().to_string();
        assert!(e.contains("line 4") && e.contains("duplicate"), "{e}");
        let unsorted = format!("{}\n{}\n{}\n{}\n", lines[0], lines[2], lines[1], lines[3]);
        let e = GbSeries::parse(&unsorted, "t.csv").unwrap_err().to_string();
        assert!(e.contains("line 3") && e.contains("sorted"), "{e}");
        let gap = format!("{}\n{}\n{}\n", lines[0], lines[1], lines[3]);
        let e = GbSeries::parse(&gap, "t.csv").unwrap_err().to_string();
        assert!(e.contains("line 3") && e.contains("gap"), "{e}");
    }
}
