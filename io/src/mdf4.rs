//! A recording as ASAM MDF 4, the file measurement tools (CANape, INCA,
//! asammdf) open: one channel group per topic, named after it, with its
//! master channel `time_s` (the simulated time, s) and one float64 channel
//! per numeric field. The topics of [`TOPICS`] are in SI, each channel with
//! the unit its name ends in ([`unit_of`]); a per-corner array is one channel
//! per corner (`wheel_m` gives `wheel_fl_m` … `wheel_rr_m`), a boolean is 0 or
//! 1, and a value a cycle does not have (JSON null) is NaN. Each
//! `/can/signals/MESSAGE` topic (a device under test's bus, decoded with its
//! DBC) follows them: a channel per signal in the DBC's unit, as its schema
//! says, NaN where a frame has no finite value; `/stimulus` (what a
//! schedule's stimuli drove) comes last, in SI as the topics of [`TOPICS`],
//! its tunables named by the caller ([`ElementNames`]). The format is written
//! by the `mf4-rs` crate.
//!
//! The recording is read once to learn each topic's channels, then once per
//! topic to write its records: only one message is held at a time, whatever
//! the run's length.

use std::io::{Seek, Write};

use mf4_rs::blocks::common::DataType;
use mf4_rs::blocks::text_block::TextBlock;
use mf4_rs::parsing::decoder::DecodedValue;
use mf4_rs::writer::MdfWriter;
use serde_json::Value;
use skyloop_core::corner::{Corner, CORNERS};

use crate::mcap_read::for_each_message;
use crate::record::{topic, TOPICS};

/// The SI unit of each unit token a field name may end in (`heave_rate_mps`:
/// `mps`), as the project names quantities.
pub const UNITS: [(&str, &str); 13] = [
    ("mps2", "m/s^2"),
    ("radps2", "rad/s^2"),
    ("radps", "rad/s"),
    ("mps", "m/s"),
    ("rad", "rad"),
    ("m", "m"),
    ("n", "N"),
    ("a", "A"),
    ("s", "s"),
    ("ms", "ms"),
    ("us", "us"),
    ("ns", "ns"),
    ("hz", "Hz"),
];

/// The name of each group's master channel.
pub const MASTER: &str = "time_s";

/// The unit of the field `name`, from the token after its last underscore;
/// empty for a count, a code or a flag (`cycle`, `controller_failsafe`).
pub fn unit_of(name: &str) -> &'static str {
    let token = name.rsplit_once('_').map_or("", |(_, t)| t);
    UNITS
        .iter()
        .find(|(t, _)| *t == token)
        .map_or("", |(_, unit)| unit)
}

/// One channel: its name, its unit and where its value is in a message.
#[derive(Debug, Clone, PartialEq)]
struct Column {
    name: String,
    unit: String,
    field: String,
    /// The element of an array field.
    index: Option<usize>,
}

/// The channel of element `i` of the array field `field`: a corner's name
/// before the unit token where the array has one value per corner.
fn element_name(field: &str, i: usize, len: usize) -> String {
    let tag = if len == CORNERS {
        Corner::ALL[i].name().to_string()
    } else {
        i.to_string()
    };
    match field.rsplit_once('_') {
        Some((stem, token)) if !unit_of(field).is_empty() => format!("{stem}_{tag}_{token}"),
        _ => format!("{field}_{tag}"),
    }
}

/// The channels of a topic whose first message is `first`: every number,
/// boolean, null and array of them, the master excepted.
fn columns(first: &serde_json::Map<String, Value>) -> Vec<Column> {
    let mut out = Vec::new();
    for (field, v) in first {
        if field == MASTER {
            continue;
        }
        match v {
            Value::Array(a) => {
                for i in 0..a.len() {
                    let name = element_name(field, i, a.len());
                    out.push(Column {
                        unit: unit_of(&name).into(),
                        name,
                        field: field.clone(),
                        index: Some(i),
                    });
                }
            }
            Value::Number(_) | Value::Bool(_) | Value::Null => out.push(Column {
                name: field.clone(),
                unit: unit_of(field).into(),
                field: field.clone(),
                index: None,
            }),
            Value::String(_) | Value::Object(_) => {}
        }
    }
    out
}

/// The channels of a `/can/signals/MESSAGE` topic, from its JSON Schema:
/// `cycle`, then each signal with the DBC unit its description holds.
fn signal_columns(schema: &[u8]) -> Option<Vec<Column>> {
    let schema: Value = serde_json::from_slice(schema).ok()?;
    let properties = schema.get("properties")?.as_object()?;
    let column = |(field, p): (&String, &Value)| {
        let number = p.get("type").and_then(Value::as_str) == Some("number");
        Column {
            name: field.clone(),
            unit: match p.get("description").and_then(Value::as_str) {
                Some(unit) if number => unit.to_string(),
                _ => String::new(),
            },
            field: field.clone(),
            index: None,
        }
    };
    let cycle = properties.get_key_value("cycle").map(column);
    let signals = properties
        .iter()
        .filter(|(field, _)| field.as_str() != "cycle")
        .map(column);
    Some(cycle.into_iter().chain(signals).collect())
}

/// Names and units for the elements of an array field that the recording
/// does not name: `/stimulus`'s `tunable` holds the controller's tunables in
/// their table's order, which skyloop-io does not know. Element `i` becomes
/// the channel `FIELD.NAME` (`tunable.skyhook.c_sky_ns_per_m`, as a stimulus
/// names its target) in `names[i]`'s unit.
#[derive(Debug, Clone, Copy)]
pub struct ElementNames<'a> {
    /// The topic (`/stimulus`).
    pub topic: &'a str,
    /// The array field (`tunable`).
    pub field: &'a str,
    /// Each element's name and SI unit ("" for a pure number).
    pub names: &'a [(&'a str, &'a str)],
}

/// Renames the channels of `topic` that `elements` names.
fn name_elements(topic: &str, columns: &mut [Column], elements: &[ElementNames<'_>]) {
    for e in elements.iter().filter(|e| e.topic == topic) {
        for c in columns.iter_mut().filter(|c| c.field == e.field) {
            if let Some((name, unit)) = c.index.and_then(|i| e.names.get(i)) {
                c.name = format!("{}.{name}", e.field);
                c.unit = unit.to_string();
            }
        }
    }
}

/// A JSON value as the channel's float: null, a missing value or a string is NaN.
fn number(v: Option<&Value>) -> f64 {
    match v {
        Some(Value::Number(n)) => n.as_f64().unwrap_or(f64::NAN),
        Some(Value::Bool(b)) => f64::from(u8::from(*b)),
        _ => f64::NAN,
    }
}

/// One channel group written.
#[derive(Debug, Clone, PartialEq)]
pub struct Group {
    /// Its topic, also its name.
    pub topic: String,
    /// Its channels besides the master.
    pub channels: usize,
    /// Its records.
    pub records: u64,
}

/// What an export wrote.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Exported {
    /// The groups: [`TOPICS`] in order, then the decoded messages of a bus by
    /// name; a topic without messages has none.
    pub groups: Vec<Group>,
    /// Messages left out because they do not decode.
    pub undecoded: u64,
    /// The first of them: its topic and sequence.
    pub first_undecoded: Option<String>,
    /// Why the recording stops short, where it does: what precedes it is exported.
    pub cut: Option<String>,
}

/// Why an export failed.
#[derive(Debug, thiserror::Error)]
pub enum ExportError {
    /// The recording cannot be read at all.
    #[error("{0}")]
    Read(String),
    /// The MDF file cannot be written.
    #[error("cannot write: {0}")]
    Write(String),
    /// The recording holds none of the exported topics.
    #[error("no message on any of {topics} or {bus}MESSAGE", topics = TOPICS.join(", "), bus = topic::CAN_SIGNALS)]
    Empty,
}

/// A message of the recording as JSON in SI, whichever its encoding.
fn decoded(m: &mcap::Message<'_>) -> Option<serde_json::Map<String, Value>> {
    match crate::proto::to_json(
        &m.channel.topic,
        &m.channel.message_encoding,
        &m.data,
        m.log_time,
    )? {
        Value::Object(o) => Some(o),
        _ => None,
    }
}

fn write_err(e: impl std::fmt::Display) -> ExportError {
    ExportError::Write(e.to_string())
}

/// Writes the topics of the MCAP `bytes` as MDF 4 to `out`, whole (the caller
/// renames it into place), with the array elements `elements` names.
pub fn export(
    bytes: &[u8],
    out: impl Write + Seek + 'static,
    elements: &[ElementNames<'_>],
) -> Result<Exported, ExportError> {
    let mut done = Exported::default();
    // The first pass: each topic's channels, from its schema (a bus's
    // messages) or its first message.
    let mut fixed: [Option<Vec<Column>>; TOPICS.len()] = Default::default();
    let mut signals: std::collections::BTreeMap<String, Vec<Column>> = Default::default();
    let (_, cut) = for_each_message(bytes, |m| {
        let t = TOPICS.iter().position(|t| *t == m.channel.topic);
        let bus = m.channel.topic.starts_with(topic::CAN_SIGNALS);
        let stimulus = m.channel.topic == topic::STIMULUS;
        if t.is_none() && !bus && !stimulus {
            return;
        }
        let Some(o) = decoded(m) else {
            done.undecoded += 1;
            done.first_undecoded
                .get_or_insert_with(|| format!("{} message {}", m.channel.topic, m.sequence));
            return;
        };
        match t {
            Some(t) => {
                fixed[t].get_or_insert_with(|| columns(&o));
            }
            None if stimulus => {
                signals.entry(m.channel.topic.clone()).or_insert_with(|| {
                    let mut c = columns(&o);
                    name_elements(&m.channel.topic, &mut c, elements);
                    c
                });
            }
            None => {
                signals.entry(m.channel.topic.clone()).or_insert_with(|| {
                    m.channel
                        .schema
                        .as_ref()
                        .and_then(|s| signal_columns(&s.data))
                        .unwrap_or_else(|| columns(&o))
                });
            }
        }
    })
    .map_err(ExportError::Read)?;
    done.cut = cut;
    let plans: Vec<(String, Vec<Column>)> = TOPICS
        .iter()
        .zip(fixed)
        .filter_map(|(t, c)| Some((t.to_string(), c?)))
        .chain(signals)
        .collect();
    if plans.is_empty() {
        return Err(ExportError::Empty);
    }

    let mut w = MdfWriter::new_from_writer(out);
    w.init_mdf_file().map_err(write_err)?;
    for (topic, layout) in &plans {
        // Each group in a data group of its own, which the writer chains.
        let cg = w.add_channel_group(None, |_| {}).map_err(write_err)?;
        w.set_channel_group_name(&cg, topic).map_err(write_err)?;
        let mut prev_cn: Option<String> = None;
        let names = std::iter::once((MASTER, "s"))
            .chain(layout.iter().map(|c| (c.name.as_str(), c.unit.as_str())));
        for (i, (name, unit)) in names.enumerate() {
            let cn = w
                .add_channel(&cg, prev_cn.as_deref(), |ch| {
                    ch.data_type = DataType::FloatLE;
                    ch.bit_count = 64;
                    ch.name = Some(name.to_string());
                })
                .map_err(write_err)?;
            if i == 0 {
                w.set_time_channel(&cn).map_err(write_err)?;
            }
            if !unit.is_empty() {
                // The unit is a text block the channel links to (cn_md_unit, link 7 of ##CN).
                const UNIT_LINK_OFFSET: u64 = 72;
                let tx = format!("tx_unit_{cn}");
                let block = TextBlock::new(unit).to_bytes().map_err(write_err)?;
                w.write_block_with_id(&block, &tx).map_err(write_err)?;
                w.update_block_link(&cn, UNIT_LINK_OFFSET, &tx)
                    .map_err(write_err)?;
            }
            prev_cn = Some(cn);
        }
        w.start_data_block_for_cg(&cg, 0).map_err(write_err)?;
        let mut row: Vec<DecodedValue> = Vec::with_capacity(layout.len() + 1);
        let mut records = 0u64;
        let mut failed: Option<ExportError> = None;
        for_each_message(bytes, |m| {
            if m.channel.topic != *topic || failed.is_some() {
                return;
            }
            let Some(o) = decoded(m) else { return };
            row.clear();
            // A bus's messages carry no time of their own: their log time is the cycle's.
            let time_s = match o.get(MASTER) {
                Some(t) => number(Some(t)),
                None => m.log_time as f64 / 1e9,
            };
            row.push(DecodedValue::Float(time_s));
            row.extend(layout.iter().map(|c| {
                let v = o.get(&c.field);
                DecodedValue::Float(number(match c.index {
                    Some(i) => v.and_then(|a| a.get(i)),
                    None => v,
                }))
            }));
            match w.write_record(&cg, &row) {
                Ok(()) => records += 1,
                Err(e) => failed = Some(write_err(e)),
            }
        })
        .map_err(ExportError::Read)?;
        if let Some(e) = failed {
            return Err(e);
        }
        w.finish_data_block(&cg).map_err(write_err)?;
        done.groups.push(Group {
            topic: topic.clone(),
            channels: layout.len(),
            records,
        });
    }
    w.finalize().map_err(write_err)?;
    Ok(done)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn units_come_from_the_last_token_of_the_name() {
        for (name, unit) in [
            ("heave_accel_mps2", "m/s^2"),
            ("roll_rate_radps", "rad/s"),
            ("pitch_accel_radps2", "rad/s^2"),
            ("speed_mps", "m/s"),
            ("steer_angle_rad", "rad"),
            ("heave_m", "m"),
            ("damper_force_n", "N"),
            ("current_cmd_fl_a", "A"),
            ("time_s", "s"),
            ("wake_latency_us", "us"),
            ("cycle", ""),
            ("command_age_cycles", ""),
            ("controller_failsafe", ""),
        ] {
            assert_eq!(unit_of(name), unit, "{name}");
        }
    }

    #[test]
    fn corner_arrays_become_a_channel_per_corner_before_the_unit() {
        assert_eq!(element_name("wheel_m", 0, 4), "wheel_fl_m");
        assert_eq!(element_name("current_cmd_a", 3, 4), "current_cmd_rr_a");
        assert_eq!(element_name("levels", 1, 2), "levels_1");
        let first = serde_json::json!({"time_s": 0.0, "cycle": 1, "wheel_m": [1, 2, 3, 4],
            "name": "x", "ok": true, "e2e_latency_us": null});
        let names: Vec<String> = columns(first.as_object().unwrap())
            .into_iter()
            .map(|c| c.name)
            .collect();
        assert_eq!(
            names,
            [
                "cycle",
                "e2e_latency_us",
                "ok",
                "wheel_fl_m",
                "wheel_fr_m",
                "wheel_rl_m",
                "wheel_rr_m"
            ]
        );
        assert!(number(Some(&Value::Null)).is_nan() && number(None).is_nan());
        let schema = br#"{"properties": {"Speed": {"type": "number", "description": "km/h"},
            "cycle": {"type": "integer", "description": "the plant cycle"}}}"#;
        let got: Vec<(String, String)> = signal_columns(schema)
            .unwrap()
            .into_iter()
            .map(|c| (c.name, c.unit))
            .collect();
        assert_eq!(
            got,
            [
                ("cycle".into(), String::new()),
                ("Speed".into(), "km/h".into())
            ]
        );
        assert_eq!(number(Some(&Value::Bool(true))), 1.0);
    }

    #[test]
    fn named_elements_take_their_names_and_units_and_the_rest_keep_their_index() {
        let first = serde_json::json!({"cycle": 1, "tunable": [null, 2.0, null], "levels": [1, 2]});
        let mut c = columns(first.as_object().unwrap());
        let names = [
            ("skyhook.c_sky_ns_per_m", "N s/m"),
            ("nnpid.learning_rate", ""),
        ];
        let e = ElementNames {
            topic: "/stimulus",
            field: "tunable",
            names: &names,
        };
        name_elements("/other", &mut c, &[e]);
        assert_eq!(c[3].name, "tunable_0");
        name_elements("/stimulus", &mut c, &[e]);
        let got: Vec<(&str, &str)> = c
            .iter()
            .map(|c| (c.name.as_str(), c.unit.as_str()))
            .collect();
        assert_eq!(
            got,
            [
                ("cycle", ""),
                ("levels_0", ""),
                ("levels_1", ""),
                ("tunable.skyhook.c_sky_ns_per_m", "N s/m"),
                ("tunable.nnpid.learning_rate", ""),
                // An element the caller does not name keeps its index.
                ("tunable_2", ""),
            ]
        );
    }
}
