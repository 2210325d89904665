//! `--json FILE`, the same in every subcommand: the report as JSON into FILE, written atomically,
//! beside the text on stdout; or, with `-`, on stdout in place of the text (for pipes).

use crate::atomic;
use serde::Serialize;
use std::io;
use std::path::PathBuf;

#[derive(Debug, Clone, PartialEq, Eq)]
pub enum JsonOut {
    Stdout,
    File(PathBuf),
}

impl std::str::FromStr for JsonOut {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "" => Err("give a file, or - for stdout".into()),
            "-" => Ok(JsonOut::Stdout),
            f => Ok(JsonOut::File(f.into())),
        }
    }
}

impl JsonOut {
    /// Writes `report` where `out` says. `true` when it went to stdout, so the caller prints no text.
    pub fn emit<T: Serialize>(out: Option<&JsonOut>, report: &T) -> io::Result<bool> {
        let Some(out) = out else { return Ok(false) };
        let mut text = serde_json::to_string_pretty(report)?;
        text.push('\n');
        match out {
            JsonOut::Stdout => {
                print!("{text}");
                Ok(true)
            }
            JsonOut::File(path) => {
                atomic::write_bytes(path, text.as_bytes()).map_err(|e| io::Error::new(e.kind(), format!("writing {}: {e}", path.display())))?;
                Ok(false)
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_file_gets_the_report_and_the_text_stays() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("r.json");
        let out: JsonOut = path.to_str().unwrap().parse().unwrap();
        assert!(!JsonOut::emit(Some(&out), &serde_json::json!({ "cost": 1.5 })).unwrap());
        let back: serde_json::Value = serde_json::from_slice(&std::fs::read(&path).unwrap()).unwrap();
        assert_eq!(back["cost"], 1.5);
        assert_eq!("-".parse::<JsonOut>().unwrap(), JsonOut::Stdout);
        assert!("".parse::<JsonOut>().is_err());
        let missing: JsonOut = dir.path().join("no/such/folder/r.json").to_str().unwrap().parse().unwrap();
        let e = JsonOut::emit(Some(&missing), &1).unwrap_err().to_string();
        assert!(e.starts_with("writing ") && e.contains("no/such/folder"), "{e}");
    }
}
