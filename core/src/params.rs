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

/// The largest parameter or schedule file read (bytes): every shipped file is
/// under 8 KiB, so 1 MiB leaves room for long comments and refuses anything that
/// is not a parameter file before it costs memory.
pub const MAX_FILE_BYTES: u64 = 1 << 20;

/// The most characters of a value echoed in an error message.
const MAX_ECHO_CHARS: usize = 80;

/// Reads a parameter file as text.
pub fn read_file(path: &Path) -> Result<String, ParamError> {
    let whole = |problem: String| ParamError {
        file: path.to_path_buf(),
        line: None,
        key: String::new(),
        problem,
    };
    read_bounded(path, MAX_FILE_BYTES, "a parameter file").map_err(whole)
}

/// Reads a regular file of at most `limit` bytes as text, counting the bytes
/// actually read (a device says its length is 0, and `/dev/zero` never ends);
/// a device, FIFO or folder is refused before it is opened for reading, so
/// nothing blocks. `what` names the kind of file in the error.
pub fn read_bounded(path: &Path, limit: u64, what: &str) -> Result<String, String> {
    let bytes = read_bounded_bytes(path, limit, what)?;
    String::from_utf8(bytes)
        .map_err(|e| format!("is not UTF-8 text (byte {})", e.utf8_error().valid_up_to()))
}

/// [`read_bounded`] of any bytes (a recording, say), not only text.
pub fn read_bounded_bytes(path: &Path, limit: u64, what: &str) -> Result<Vec<u8>, String> {
    use std::io::Read;
    let meta = std::fs::metadata(path).map_err(|e| format!("cannot read: {e}"))?;
    if !meta.is_file() {
        return Err(format!(
            "is not a regular file ({}); {what} must be one",
            kind_of(&meta)
        ));
    }
    let file = std::fs::File::open(path).map_err(|e| format!("cannot read: {e}"))?;
    let mut bytes = Vec::new();
    file.take(limit + 1)
        .read_to_end(&mut bytes)
        .map_err(|e| format!("cannot read: {e}"))?;
    if bytes.len() as u64 > limit {
        return Err(format!("is more than the {limit} bytes {what} may have"));
    }
    Ok(bytes)
}

fn kind_of(meta: &std::fs::Metadata) -> &'static str {
    use std::os::unix::fs::FileTypeExt;
    let t = meta.file_type();
    match () {
        _ if t.is_dir() => "a folder",
        _ if t.is_fifo() => "a FIFO",
        _ if t.is_char_device() => "a character device",
        _ if t.is_block_device() => "a block device",
        _ if t.is_socket() => "a socket",
        _ => "not a file",
    }
}

/// Parses TOML text that came from `path` (used for errors only). The error is
/// one line: toml's message with the line of its span and the key on that line.
pub fn parse_toml<T: DeserializeOwned>(path: &Path, text: &str) -> Result<T, ParamError> {
    toml::from_str(text).map_err(|e| {
        let mut line = e
            .span()
            .map(|s| text[..s.start.min(text.len())].matches('\n').count() + 1);
        let mut key = line.map(|l| key_at_line(text, l)).unwrap_or_default();
        // Tagged tables are read whole, so serde points at the table: find the field in it.
        if let Some(field) = e
            .message()
            .strip_prefix("unknown field `")
            .and_then(|r| r.split('`').next())
        {
            let dotted = if key.is_empty() {
                field.to_string()
            } else {
                format!("{key}.{field}")
            };
            if let Some(l) = key_line(text, &dotted) {
                (line, key) = (Some(l), dotted);
            }
        }
        // Likewise for a value: find the key in the table that holds it.
        if let Some(value) = e
            .message()
            .strip_prefix("unknown variant `")
            .and_then(|r| r.split('`').next())
        {
            if let Some((l, k)) = value_line(text, &key, value) {
                (line, key) = (Some(l), k);
            }
        }
        ParamError {
            file: path.to_path_buf(),
            line,
            key,
            problem: one_line(e.message()),
        }
    })
}

/// Text for a one-line message: line breaks folded, long values cut.
pub fn one_line(text: &str) -> String {
    let folded = text.split_whitespace().collect::<Vec<_>>().join(" ");
    if folded.chars().count() > 4 * MAX_ECHO_CHARS {
        let cut: String = folded.chars().take(4 * MAX_ECHO_CHARS).collect();
        format!("{cut}...")
    } else {
        folded
    }
}

use crate::numbers::exact as number;

/// A value as an error message echoes it: at most 80 characters.
pub fn echo(value: &str) -> String {
    if value.chars().count() > MAX_ECHO_CHARS {
        let cut: String = value.chars().take(MAX_ECHO_CHARS).collect();
        format!("{cut}...")
    } else {
        value.to_string()
    }
}

/// The line and dotted key of the first `key = "value"` in `table` (or, for an
/// array of tables, in any of its entries).
fn value_line(text: &str, table: &str, value: &str) -> Option<(usize, String)> {
    let mut headers = Headers::new();
    let mut current = String::new();
    let quoted = format!("\"{value}\"");
    for (n, raw) in text.lines().enumerate() {
        let l = raw.trim();
        if let Some(path) = headers.resolve(l) {
            current = path;
            continue;
        }
        if current == table {
            if let Some((k, v)) = l.split_once('=') {
                if v.trim() == quoted || v.trim().starts_with(&format!("{quoted} ")) {
                    let k = k.trim();
                    return Some((
                        n + 1,
                        if table.is_empty() {
                            k.to_string()
                        } else {
                            format!("{table}.{k}")
                        },
                    ));
                }
            }
        }
    }
    None
}

/// The dotted key assigned on 1-based `line` of TOML `text` (with its table
/// header), or the header itself when the line is one; empty when neither.
fn key_at_line(text: &str, line: usize) -> String {
    let mut headers = Headers::new();
    let mut table = String::new();
    for (n, raw) in text.lines().enumerate() {
        let l = raw.trim();
        if let Some(path) = headers.resolve(l) {
            table = path;
            if n + 1 == line {
                return table;
            }
        } else if n + 1 == line {
            let key = l.split('=').next().unwrap_or("").trim().trim_matches('"');
            if key.is_empty() || !l.contains('=') {
                return table;
            }
            return if table.is_empty() {
                key.to_string()
            } else {
                format!("{table}.{key}")
            };
        }
    }
    String::new()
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
        Checker {
            file,
            text: None,
            prefix: String::new(),
        }
    }

    /// A checker that also names the line of each key, found in the file's `text`.
    pub fn with_text(file: &'a Path, text: &'a str) -> Self {
        Checker {
            file,
            text: Some(text),
            prefix: String::new(),
        }
    }

    /// A checker for the keys of table `table` (e.g. `front`).
    pub fn table(&self, table: &str) -> Checker<'a> {
        Checker {
            file: self.file,
            text: self.text,
            prefix: format!("{}{}.", self.prefix, table),
        }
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
            Err(self.error(key, format!("must be a finite number, got {}", number(v))))
        }
    }

    /// A finite number greater than zero.
    pub fn positive(&self, key: &str, v: f64) -> Result<f64, ParamError> {
        self.finite(key, v)?;
        if v > 0.0 {
            Ok(v)
        } else {
            Err(self.error(key, format!("must be greater than zero, got {}", number(v))))
        }
    }

    /// A whole number in `[lo, hi]`.
    pub fn count(&self, key: &str, v: u64, lo: u64, hi: u64) -> Result<u64, ParamError> {
        if (lo..=hi).contains(&v) {
            Ok(v)
        } else {
            Err(self.error(key, format!("must lie in [{lo}, {hi}], got {v}")))
        }
    }

    /// A finite number in `[lo, hi]`.
    pub fn within(&self, key: &str, v: f64, lo: f64, hi: f64) -> Result<f64, ParamError> {
        self.finite(key, v)?;
        if (lo..=hi).contains(&v) {
            Ok(v)
        } else {
            Err(self.error(key, format!("must lie in [{lo}, {hi}], got {}", number(v))))
        }
    }
}

/// Table headers of a TOML text, resolved to indexed paths: `[[case]]` twice
/// then `[[case.expect]]` gives `case[0]`, `case[1]`, `case[1].expect[0]`.
struct Headers {
    counts: std::collections::HashMap<String, usize>,
}

impl Headers {
    fn new() -> Self {
        Headers {
            counts: std::collections::HashMap::new(),
        }
    }

    /// The indexed path of header line `line` (trimmed), if it is one.
    fn resolve(&mut self, line: &str) -> Option<String> {
        let (array, name) = if let Some(h) = line.strip_prefix("[[") {
            (true, h.trim_end().trim_end_matches("]]").trim())
        } else if let Some(h) = line.strip_prefix('[') {
            (false, h.trim_end().trim_end_matches(']').trim())
        } else {
            return None;
        };
        let mut path = String::new();
        let parts: Vec<&str> = name.split('.').map(str::trim).collect();
        for (i, part) in parts.iter().enumerate() {
            if !path.is_empty() {
                path.push('.');
            }
            path.push_str(part);
            let last = i + 1 == parts.len();
            if last && array {
                let k = self.counts.entry(path.clone()).or_insert(0);
                *k += 1;
                path = format!("{path}[{}]", *k - 1);
            } else if let Some(k) = self.counts.get(&path) {
                // A table inside the latest entry of an array of tables.
                path = format!("{path}[{}]", k - 1);
            }
        }
        Some(path)
    }
}

/// The 1-based line where dotted `key` is assigned in TOML `text`: the last part
/// is the key, the rest its table header; `task[1]` names the second
/// `[[...task]]` table. An indexed last part (`c0[1]`) reports its base key.
pub fn key_line(text: &str, dotted: &str) -> Option<usize> {
    let (table, key) = match dotted.rfind('.') {
        Some(i) => (&dotted[..i], &dotted[i + 1..]),
        None => ("", dotted),
    };
    let key = key.split('[').next().unwrap_or(key);
    let mut headers = Headers::new();
    let mut current = String::new();
    for (n, raw) in text.lines().enumerate() {
        let line = raw.trim();
        if let Some(path) = headers.resolve(line) {
            current = path;
            // A key naming an array of tables without an index names its first entry.
            if current == dotted || (!dotted.contains('[') && current == format!("{dotted}[0]")) {
                return Some(n + 1);
            }
            continue;
        }
        if current == table || (!table.contains('[') && strip_indices(&current) == table) {
            if let Some(rest) = line.strip_prefix(key) {
                if rest.trim_start().starts_with('=') {
                    return Some(n + 1);
                }
            }
        }
    }
    None
}

fn strip_indices(path: &str) -> String {
    let mut out = String::new();
    let mut skip = false;
    for ch in path.chars() {
        match ch {
            '[' => skip = true,
            ']' => skip = false,
            c if !skip => out.push(c),
            _ => {}
        }
    }
    out
}

/// Up to five of `names` closest to `name`: by edit distance, within a third
/// of its length (at least 3), or sharing its last part (`roll_rad`), or
/// holding it whole (`skyhook.c_sky`).
pub fn closest<'n>(name: &str, names: impl Iterator<Item = &'n str>) -> Vec<String> {
    let within = (name.chars().count() / 3).max(3);
    let tail = name.rsplit('.').next().unwrap_or(name);
    let mut near: Vec<(usize, &str)> = names
        .filter_map(|n| {
            let d = distance(name, n);
            let shares = n.rsplit('.').next() == Some(tail) || n.contains(name);
            (d <= within || shares).then_some((d, n))
        })
        .collect();
    near.sort();
    near.into_iter()
        .take(5)
        .map(|(_, n)| n.to_string())
        .collect()
}

/// Levenshtein distance, in characters.
fn distance(a: &str, b: &str) -> usize {
    let b: Vec<char> = b.chars().collect();
    let mut row: Vec<usize> = (0..=b.len()).collect();
    for (i, ca) in a.chars().enumerate() {
        let mut diagonal = row[0];
        row[0] = i + 1;
        for (j, &cb) in b.iter().enumerate() {
            let above = row[j + 1];
            row[j + 1] = (above + 1)
                .min(row[j] + 1)
                .min(diagonal + (ca != cb) as usize);
            diagonal = above;
        }
    }
    row[b.len()]
}

#[cfg(test)]
mod tests {
    use super::*;

    const TEXT: &str = "duration_s = 5.0\n[road]\nkind = \"flat\"\n[[realtime.task]]\nname = \"plant\"\n[[realtime.task]]\nname = \"controller\"\npriority = 120\n";

    #[test]
    fn key_lines_find_tables_keys_and_array_entries() {
        assert_eq!(key_line(TEXT, "duration_s"), Some(1));
        assert_eq!(key_line(TEXT, "road"), Some(2));
        assert_eq!(key_line(TEXT, "road.kind"), Some(3));
        assert_eq!(key_line(TEXT, "realtime.task[1].priority"), Some(8));
        assert_eq!(key_line(TEXT, "realtime.task[0].name"), Some(5));
        assert_eq!(key_line(TEXT, "realtime.task[1]"), Some(6));
        assert_eq!(key_line(TEXT, "road.speed_kmh"), None);
        let nested = "[[case]]\nname = \"a\"\n[[case.expect]]\nmetric = \"x\"\n[[case]]\nname = \"b\"\n[[case.expect]]\nmetric = \"y\"\n[[case.expect]]\nmetric = \"z\"\n";
        assert_eq!(key_line(nested, "case[1].expect[1].metric"), Some(10));
        assert_eq!(key_line(nested, "case[0].expect[0].metric"), Some(4));
        assert_eq!(key_line(nested, "case[1].name"), Some(6));
    }

    #[derive(Debug, serde::Deserialize)]
    #[serde(deny_unknown_fields)]
    #[allow(dead_code)]
    struct Small {
        duration_s: f64,
        road: Road,
    }

    #[derive(Debug, serde::Deserialize)]
    #[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
    #[allow(dead_code)]
    enum Road {
        Flat,
        Sine { amplitude_m: f64 },
    }

    #[test]
    fn toml_errors_are_one_line_with_line_and_key() {
        let e = parse_toml::<Small>(
            Path::new("s.toml"),
            "duration_s = 1.0\n[road]\nkind = \"flta\"\n",
        )
        .unwrap_err();
        assert_eq!(e.line, Some(3), "{e}");
        assert_eq!(e.key, "road.kind");
        assert!(
            e.problem.contains("flta") && e.problem.contains("flat"),
            "{e}"
        );
        assert!(!e.to_string().contains('\n'));
        let e = parse_toml::<Small>(
            Path::new("s.toml"),
            "duration_s = 1.0\n[road]\nkind = \"sine\"\namplitude = 2\n",
        )
        .unwrap_err();
        assert_eq!(e.line, Some(4), "{e}");
        assert!(e.problem.contains("amplitude"), "{e}");
        let e = parse_toml::<Small>(
            Path::new("s.toml"),
            &format!("duration_s = {}\n", "9".repeat(5000)),
        )
        .unwrap_err();
        assert!(e.to_string().len() < 600, "{}", e.to_string().len());
    }
}
