//! Loading parameter files: TOML into `Raw*` structs, then checked values.
//!
//! Every error names the file and the key, so that a bench engineer can fix a
//! parameter file without reading the source.

use std::fmt;
use std::path::{Path, PathBuf};

use serde::de::DeserializeOwned;

/// A parameter file that could not be read, parsed or accepted.
#[derive(Debug, Clone, PartialEq)]
pub struct ParamError {
    /// The file the value came from.
    pub file: PathBuf,
    /// The line of the key in the file (1-based), where known.
    pub line: Option<usize>,
    /// The dotted key (`front.spring_rate_n_per_m`); empty when the whole file is at fault.
    pub key: String,
    /// What is wrong with it.
    pub problem: String,
}

impl fmt::Display for ParamError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.file.display())?;
        if let Some(line) = self.line {
            write!(f, ":{line}")?;
        }
        if self.key.is_empty() {
            write!(f, ": {}", self.problem)
        } else {
            write!(f, ": key `{}`: {}", self.key, self.problem)
        }
    }
}

impl std::error::Error for ParamError {}

/// Reads and parses a TOML file into `T`; parse errors keep toml's line and column.
pub fn load_toml<T: DeserializeOwned>(path: &Path) -> Result<T, ParamError> {
    parse_toml(path, &read_file(path)?)
}

/// Reads a parameter file as text.
pub fn read_file(path: &Path) -> Result<String, ParamError> {
    std::fs::read_to_string(path).map_err(|e| ParamError {
        file: path.to_path_buf(),
        line: None,
        key: String::new(),
        problem: format!("cannot read: {e}"),
    })
}

/// Parses TOML text that came from `path` (used for errors only).
pub fn parse_toml<T: DeserializeOwned>(path: &Path, text: &str) -> Result<T, ParamError> {
    toml::from_str(text).map_err(|e| ParamError {
        file: path.to_path_buf(),
        // toml's message carries the line and column itself.
        line: None,
        key: String::new(),
        problem: e.to_string().trim_end().replace('\n', "\n  "),
    })
}

/// Checks values of one file against their allowed ranges, naming file and key.
pub struct Checker<'a> {
    file: &'a Path,
    text: Option<&'a str>,
    prefix: String,
}

impl<'a> Checker<'a> {
    /// A checker for keys at the top level of `file`.
    pub fn new(file: &'a Path) -> Self {
        Checker { file, text: None, prefix: String::new() }
    }

    /// A checker that also names the line of each key, found in the file's `text`.
    pub fn with_text(file: &'a Path, text: &'a str) -> Self {
        Checker { file, text: Some(text), prefix: String::new() }
    }

    /// A checker for the keys of table `table` (e.g. `front`).
    pub fn table(&self, table: &str) -> Checker<'a> {
        Checker { file: self.file, text: self.text, prefix: format!("{}{}.", self.prefix, table) }
    }

    /// The error for `key` with `problem`.
    pub fn error(&self, key: &str, problem: impl Into<String>) -> ParamError {
        let key = format!("{}{}", self.prefix, key);
        ParamError {
            file: self.file.to_path_buf(),
            line: self.text.and_then(|t| key_line(t, &key)),
            key,
            problem: problem.into(),
        }
    }

    /// A finite number.
    pub fn finite(&self, key: &str, v: f64) -> Result<f64, ParamError> {
        if v.is_finite() {
            Ok(v)
        } else {
            Err(self.error(key, format!("must be a finite number, got {v}")))
        }
    }

    /// A finite number greater than zero.
    pub fn positive(&self, key: &str, v: f64) -> Result<f64, ParamError> {
        self.finite(key, v)?;
        if v > 0.0 {
            Ok(v)
        } else {
            Err(self.error(key, format!("must be greater than zero, got {v}")))
        }
    }

    /// A finite number that is zero or more.
    pub fn non_negative(&self, key: &str, v: f64) -> Result<f64, ParamError> {
        self.finite(key, v)?;
        if v >= 0.0 {
            Ok(v)
        } else {
            Err(self.error(key, format!("must not be negative, got {v}")))
        }
    }

    /// A finite number in `[lo, hi]`.
    pub fn within(&self, key: &str, v: f64, lo: f64, hi: f64) -> Result<f64, ParamError> {
        self.finite(key, v)?;
        if (lo..=hi).contains(&v) {
            Ok(v)
        } else {
            Err(self.error(key, format!("must lie in [{lo}, {hi}], got {v}")))
        }
    }
}

/// The 1-based line where dotted `key` is assigned in TOML `text`: the last part
/// is the key, the rest its table header. Keys inside arrays of tables and
/// indexed keys (`c0[1]`) report the line of their base key, or none.
pub fn key_line(text: &str, dotted: &str) -> Option<usize> {
    let base = dotted.split('[').next().unwrap_or(dotted);
    let (table, key) = match base.rfind('.') {
        Some(i) => (&base[..i], &base[i + 1..]),
        None => ("", base),
    };
    let mut current = String::new();
    for (n, raw) in text.lines().enumerate() {
        let line = raw.trim();
        if line.starts_with('[') {
            current = line.trim_matches(|c| c == '[' || c == ']').trim().to_string();
            if current == base {
                // The key names a whole table.
                return Some(n + 1);
            }
            continue;
        }
        if current == table {
            if let Some(rest) = line.strip_prefix(key) {
                if rest.trim_start().starts_with('=') {
                    return Some(n + 1);
                }
            }
        }
    }
    None
}
