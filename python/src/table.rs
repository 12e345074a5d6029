//! `Run.table(topic)`: the messages of one recorded topic of a run's
//! `run.mcap` as columns, in the SI units and names of the JSON twins
//! (`skyloop_io::proto::to_json`): `roll_rad`, not the recording's fixed-point
//! `roll_urad`. An array field becomes one column per element, `wheel_m[0]`...

use std::collections::BTreeMap;
use std::path::Path;

use pyo3::prelude::*;
use serde_json::Value;
use skyloop_io::mcap_read::{for_each_message, MAX_RECORDING_BYTES};
use skyloop_io::proto::to_json;

use crate::errors::{detached, RunError};

/// `{"rows": n, "columns": {name: [value per message]}}` of `topic` in the
/// recording at `path`, as JSON text; a non-finite value is null.
#[pyfunction]
pub fn table(py: Python<'_>, path: std::path::PathBuf, topic: String) -> PyResult<String> {
    detached(py, || {
        let columns = read(&path, &topic).map_err(RunError::new_err)?;
        let rows = columns.values().map(Vec::len).max().unwrap_or(0);
        serde_json::to_string(&serde_json::json!({"rows": rows, "columns": columns}))
            .map_err(|e| RunError::new_err(format!("cannot serialise: {e}")))
    })
}

fn read(path: &Path, topic: &str) -> Result<BTreeMap<String, Vec<Value>>, String> {
    let shown = path.display();
    let size = std::fs::metadata(path)
        .map_err(|e| format!("{shown}: cannot read: {e}"))?
        .len();
    if size > MAX_RECORDING_BYTES {
        return Err(format!(
            "{shown}: {size} bytes, more than the {MAX_RECORDING_BYTES} a recording may have"
        ));
    }
    let bytes = std::fs::read(path).map_err(|e| format!("{shown}: cannot read: {e}"))?;
    let mut columns: BTreeMap<String, Vec<Value>> = BTreeMap::new();
    let mut topics = std::collections::BTreeSet::new();
    let mut rows = 0usize;
    let mut undecoded = 0u64;
    let (_, short) = for_each_message(&bytes, |m| {
        if m.channel.topic != topic {
            topics.insert(m.channel.topic.clone());
            return;
        }
        let Some(Value::Object(fields)) =
            to_json(topic, &m.channel.message_encoding, &m.data, m.log_time)
        else {
            undecoded += 1;
            return;
        };
        for (name, v) in fields {
            match v {
                Value::Array(items) => {
                    for (i, x) in items.into_iter().enumerate() {
                        put(&mut columns, format!("{name}[{i}]"), rows, x);
                    }
                }
                x => put(&mut columns, name, rows, x),
            }
        }
        rows += 1;
    })
    .map_err(|why| format!("{shown}: not a recording: {why}"))?;
    if undecoded > 0 {
        return Err(format!(
            "{shown}: topic `{topic}`: {undecoded} messages skyloop cannot decode as columns"
        ));
    }
    if rows == 0 {
        let named: Vec<&str> = topics.iter().map(String::as_str).collect();
        let tail = short
            .map(|s| format!(" (the file stops short: {s})"))
            .unwrap_or_default();
        return Err(format!(
            "{shown}: no message on topic `{topic}`; it has {}{tail}",
            if named.is_empty() {
                "none".to_string()
            } else {
                named.join(", ")
            }
        ));
    }
    for c in columns.values_mut() {
        c.resize(rows, Value::Null);
    }
    Ok(columns)
}

/// Puts `x` in row `row` of column `name`, which earlier messages may have lacked.
fn put(columns: &mut BTreeMap<String, Vec<Value>>, name: String, row: usize, x: Value) {
    let c = columns.entry(name).or_default();
    c.resize(row, Value::Null);
    c.push(x);
}
