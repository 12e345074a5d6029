//! How a schedule is run: pacing, transport, interface, and a cut of its length.
//! These come from the command line (or a schedule's `[run]` table) and travel
//! with the resolved schedule to the nodes.

use std::str::FromStr;

use serde::{Deserialize, Serialize};

/// How the loops are paced.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Mode {
    /// Against the wall clock: absolute-time wake-ups, deadlines, misses.
    #[default]
    Realtime,
    /// As fast as possible, the plant waiting for each command: deterministic.
    Lockstep,
}

/// Which transport carries sensor frames and commands.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Transport {
    /// iceoryx2 shared memory.
    #[default]
    Shm,
    /// SocketCAN.
    Can,
}

impl Mode {
    /// The name in summaries and on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Mode::Realtime => "realtime",
            Mode::Lockstep => "lockstep",
        }
    }
}

impl Transport {
    /// The name in summaries and on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Transport::Shm => "shm",
            Transport::Can => "can",
        }
    }
}

impl FromStr for Mode {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "realtime" => Ok(Mode::Realtime),
            "lockstep" => Ok(Mode::Lockstep),
            _ => Err(format!("`{s}`: use realtime or lockstep")),
        }
    }
}

impl FromStr for Transport {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "shm" => Ok(Transport::Shm),
            "can" => Ok(Transport::Can),
            _ => Err(format!("`{s}`: use shm or can")),
        }
    }
}

fn default_iface() -> String {
    "vcan0".into()
}

/// The `[run]` table.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunOptions {
    /// Pacing.
    #[serde(default)]
    pub mode: Mode,
    /// Transport of sensor frames and commands.
    #[serde(default)]
    pub transport: Transport,
    /// The SocketCAN interface for `transport = "can"`.
    #[serde(default = "default_iface")]
    pub can_iface: String,
    /// Run only the first this many seconds; the road stays the whole schedule's.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub duration_s: Option<f64>,
    /// In lockstep, the CPU that the plant and the controller share (default:
    /// `realtime.plant.cpu`, or else the last CPU the run may use); parallel
    /// lockstep cases are given one each.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub lockstep_cpu: Option<usize>,
    /// In lockstep, how long a node may be silent before the run stops with
    /// an error naming it (s; default [`LOCKSTEP_SILENCE_S`]). A slow or
    /// stopped peer is otherwise waited for: lockstep never goes on without it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub lockstep_silence_s: Option<f64>,
    /// In lockstep, at most this many simulated seconds per second of the wall
    /// clock (1: real time; default: as fast as it goes): a run a person follows
    /// in a live view or tunes over XCP. It delays cycles only; the result is the same.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub lockstep_speed_max: Option<f64>,
}

/// The default of `run.lockstep_silence_s`.
pub const LOCKSTEP_SILENCE_S: f64 = 60.0;

impl RunOptions {
    /// The lockstep plant's least wall time per cycle of `step_ns`, from `lockstep_speed_max`.
    pub fn lockstep_period_ns(&self, step_ns: u64) -> Option<u64> {
        self.lockstep_speed_max
            .map(|x| (step_ns as f64 / x).round() as u64)
    }

    /// `lockstep_silence_s` in ns.
    pub fn lockstep_silence_ns(&self) -> u64 {
        (self.lockstep_silence_s.unwrap_or(LOCKSTEP_SILENCE_S) * 1e9) as u64
    }
}

impl Default for RunOptions {
    fn default() -> Self {
        RunOptions {
            mode: Mode::default(),
            transport: Transport::default(),
            can_iface: default_iface(),
            duration_s: None,
            lockstep_cpu: None,
            lockstep_silence_s: None,
            lockstep_speed_max: None,
        }
    }
}
