//! The `[record]` table: what a run writes to `run.mcap`.
//!
//! ```toml
//! [record]
//! mode = "full"            # full (every cycle), preview (every cycle at preview_hz) or off
//! encoding = "protobuf"    # protobuf (default) or json
//! topics = ["/plant/state", "/timing"]   # default: every topic
//! preview_hz = 100         # the rate of a preview; divides the 1 kHz loop rate
//! ```
//!
//! Off writes no file at all: the summary's figures are computed on the fly and
//! need no recording.

use serde::{Deserialize, Serialize};
use skyloop_core::params::{Checker, ParamError};
use skyloop_io::record::{Encoding, RecordOptions, TOPICS};

use super::limits;

/// How much is recorded.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum RecordMode {
    /// Every cycle.
    #[default]
    Full,
    /// One cycle in `1000 / preview_hz`.
    Preview,
    /// Nothing: no file.
    Off,
}

impl RecordMode {
    /// Its name in summaries.
    pub fn name(self) -> &'static str {
        match self {
            RecordMode::Full => "full",
            RecordMode::Preview => "preview",
            RecordMode::Off => "off",
        }
    }
}

impl std::str::FromStr for RecordMode {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        [RecordMode::Full, RecordMode::Preview, RecordMode::Off]
            .into_iter()
            .find(|m| m.name() == s)
            .ok_or_else(|| format!("`{s}`: use full, preview or off"))
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
enum RawEncoding {
    #[default]
    Protobuf,
    Json,
}

fn default_preview_hz() -> f64 {
    100.0
}

/// The table as written.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawRecord {
    #[serde(default)]
    mode: RecordMode,
    #[serde(default)]
    encoding: RawEncoding,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    topics: Option<Vec<String>>,
    #[serde(default = "default_preview_hz")]
    preview_hz: f64,
}

impl Default for RawRecord {
    fn default() -> Self {
        RawRecord {
            mode: RecordMode::Full,
            encoding: RawEncoding::Protobuf,
            topics: None,
            preview_hz: default_preview_hz(),
        }
    }
}

/// What a run records, checked.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Recording {
    /// Full, preview or off.
    pub mode: RecordMode,
    /// Encoding, topics and decimation for the recorder.
    pub options: RecordOptions,
}

impl Recording {
    /// The topics recorded, by name.
    pub fn topics(&self) -> Vec<&'static str> {
        if self.mode == RecordMode::Off {
            return Vec::new();
        }
        TOPICS
            .iter()
            .enumerate()
            .filter(|(i, _)| self.options.topics & (1 << i) != 0)
            .map(|(_, t)| *t)
            .collect()
    }
}

impl RawRecord {
    pub(crate) fn check(&self, parent: &Checker<'_>) -> Result<Recording, ParamError> {
        let c = parent.table("record");
        let mut options = RecordOptions {
            encoding: match self.encoding {
                RawEncoding::Protobuf => Encoding::Protobuf,
                RawEncoding::Json => Encoding::Json,
            },
            ..RecordOptions::default()
        };
        if let Some(topics) = &self.topics {
            if topics.is_empty() {
                return Err(c.error(
                    "topics",
                    "names no topic: use mode = \"off\" to record nothing",
                ));
            }
            options.topics = 0;
            for t in topics {
                let Some(i) = TOPICS.iter().position(|k| k == t) else {
                    return Err(c.error(
                        "topics",
                        format!("`{t}` is no topic: use {}", TOPICS.join(", ")),
                    ));
                };
                options.topics |= 1 << i;
            }
        }
        if self.mode == RecordMode::Preview {
            let loop_hz = 1.0 / limits::PLANT_STEP_S;
            let hz = c.within("preview_hz", self.preview_hz, 1.0, loop_hz)?;
            let every = loop_hz / hz;
            if (every - every.round()).abs() > 1e-9 {
                return Err(c.error(
                    "preview_hz",
                    format!("must divide the loop's {loop_hz} Hz, got {hz}"),
                ));
            }
            options.every_cycles = every.round() as u32;
        }
        Ok(Recording {
            mode: self.mode,
            options,
        })
    }
}
