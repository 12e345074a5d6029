//! The MCAP recorder.
//!
//! The real-time loop hands one [`CycleRecord`] per cycle to a bounded lock-free
//! queue (crossbeam `ArrayQueue`); a normal-priority thread drains it every logger period (10 ms by default)
//! and writes four JSON channels, each with its JSON Schema, so that any MCAP
//! reader decodes them without skyloop:
//!
//! | topic | content |
//! |---|---|
//! | `/plant/state` | body and wheel motion, deflections, damper and tyre forces, effective currents |
//! | `/plant/sensors` | the sensor frame sent to the controller, one field per channel, and `valid` |
//! | `/controller/command` | the command applied this cycle and the frame it answered |
//! | `/timing` | wake-up latency, execution times, end-to-end latency of the last command taken up this cycle (and the frame it answers), command age, misses |
//! | `/plant/take_up` | one message per command the plant took up: the frame it answers, the controller task cycle that sent it, its latencies and currents |
//!
//! A late command is taken up at the start of the next cycle and that cycle's own
//! answer during its watch, so one cycle can take up two or more; `/timing` shows
//! the last, `/plant/take_up` every one (up to [`MAX_TAKE_UPS`] a cycle, the rest counted).
//!
//! Messages are stamped with simulated time (`log_time`) and the machine's
//! monotonic clock (`publish_time`). Chunks are zstd-compressed and written out
//! at least every second, so a run that is killed leaves a file that streaming
//! readers open up to its last chunk. A record the queue cannot take is dropped
//! and counted, never lost silently.

use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use crossbeam::queue::ArrayQueue;
use serde::Serialize;
use serde_json::{json, Map};
use skyloop_core::channel::{Channel, CHANNELS};

/// Take-ups one cycle records; the loop counts any beyond.
pub const MAX_TAKE_UPS: usize = 3;

/// A command the plant took up.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct TakeUp {
    /// Monotonic clock when it was taken up (ns).
    pub taken_up_ns: u64,
    /// The sensor cycle it answers.
    pub answers_cycle: u64,
    /// The controller task cycle that sent it, or -1 where the transport does not say.
    pub task_cycle: i64,
    /// Sensor frame published to this take-up (ns).
    pub e2e_latency_ns: i64,
    /// Controller execution time reported with it (ns), or -1.
    pub controller_exec_ns: i64,
    /// Controller wake-up latency reported with it (ns).
    pub controller_wake_latency_ns: i64,
    /// Its damper current commands (A).
    pub current_cmd_a: [f64; 4],
    /// Its fail-safe code.
    pub controller_failsafe: u8,
}

/// Everything recorded of one cycle.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct CycleRecord {
    /// Plant cycle.
    pub cycle: u64,
    /// Simulated time (s).
    pub time_s: f64,
    /// Monotonic clock at the cycle's wake-up (ns).
    pub wall_ns: u64,
    /// Heave (m), heave rate (m/s), pitch (rad), pitch rate, roll (rad), roll rate, yaw rate (rad/s).
    pub body: [f64; 7],
    /// Heave (m/s^2), pitch (rad/s^2), roll (rad/s^2) and lateral (m/s^2) accelerations.
    pub accel: [f64; 4],
    /// Wheel displacements (m).
    pub wheel_m: [f64; 4],
    /// Suspension deflections from static (m).
    pub deflection_m: [f64; 4],
    /// Damper forces (N).
    pub damper_force_n: [f64; 4],
    /// Tyre forces (N).
    pub tyre_force_n: [f64; 4],
    /// Effective damper currents (A).
    pub current_eff_a: [f64; 4],
    /// The sensor frame sent.
    pub sensors: [f64; CHANNELS],
    /// Its valid bits.
    pub sensors_valid: u32,
    /// The command applied this cycle (A).
    pub current_cmd_a: [f64; 4],
    /// The sensor cycle that command answered, or -1 for none yet.
    pub command_cycle: i64,
    /// The controller's fail-safe code in that command.
    pub controller_failsafe: u8,
    /// The plant's own fail-safe (controller silent) engaged.
    pub plant_failsafe: bool,
    /// Wake-up latency (ns).
    pub wake_latency_ns: i64,
    /// Plant execution time (ns).
    pub exec_ns: u64,
    /// End-to-end latency of the command taken up this cycle (ns), or -1.
    pub e2e_latency_ns: i64,
    /// Controller execution time reported with that command (ns), or -1.
    pub controller_exec_ns: i64,
    /// The sensor cycle answered by the command taken up this cycle, or -1.
    pub taken_up_cycle: i64,
    /// The controller task cycle that sent the command taken up this cycle, or -1.
    pub taken_up_task_cycle: i64,
    /// Controller wake-up latency reported with that command (ns).
    pub controller_wake_latency_ns: i64,
    /// Age of the applied command in cycles.
    pub command_age_cycles: u64,
    /// This cycle missed its command deadline.
    pub deadline_miss: bool,
    /// Commands taken up this cycle, the first `take_ups_len`.
    pub take_ups: [TakeUp; MAX_TAKE_UPS],
    /// How many of `take_ups` are filled.
    pub take_ups_len: u8,
}

impl CycleRecord {
    /// The record of cycle `cycle`, woken at `wall_ns` with `wake_latency_ns`; nothing taken up yet.
    #[inline]
    pub fn at(cycle: u64, wall_ns: u64, wake_latency_ns: i64) -> Self {
        CycleRecord {
            cycle,
            wall_ns,
            wake_latency_ns,
            e2e_latency_ns: -1,
            controller_exec_ns: -1,
            taken_up_cycle: -1,
            taken_up_task_cycle: -1,
            command_cycle: -1,
            ..CycleRecord::default()
        }
    }

    /// Notes a take-up; false when the record has no room left for it.
    #[inline]
    pub fn add_take_up(&mut self, t: TakeUp) -> bool {
        let n = self.take_ups_len as usize;
        if n == MAX_TAKE_UPS {
            return false;
        }
        self.take_ups[n] = t;
        self.take_ups_len += 1;
        true
    }
}

/// What the recorder did.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct RecordStats {
    /// Records written.
    pub written: u64,
    /// Records the queue could not take.
    pub dropped: u64,
}

/// A running recorder.
pub struct Recorder {
    queue: Arc<ArrayQueue<CycleRecord>>,
    dropped: Arc<AtomicU64>,
    stop: Arc<AtomicBool>,
    handle: Option<JoinHandle<Result<u64, String>>>,
    path: PathBuf,
}

impl Recorder {
    /// Starts a recorder writing `path`, with a queue of `capacity` records
    /// drained every `drain_period_ns`.
    pub fn start(path: &Path, capacity: usize, run_name: &str, drain_period_ns: u64) -> Result<Self, String> {
        let file = File::create(path).map_err(|e| format!("{}: cannot create: {e}", path.display()))?;
        let mut writer = mcap::WriteOptions::new()
            // zstd's fastest level, in this thread: no compression workers competing
            // with the real-time loops for a small machine's cores.
            .compression(Some(mcap::Compression::Zstd))
            .compression_level(1)
            .compression_threads(0)
            .chunk_size(Some(256 * 1024))
            .profile("")
            .library(format!("skyloop {}", env!("CARGO_PKG_VERSION")))
            .create(BufWriter::new(file))
            .map_err(|e| format!("{}: {e}", path.display()))?;
        let channels = Channels::add(&mut writer, run_name).map_err(|e| format!("{}: {e}", path.display()))?;
        let queue = Arc::new(ArrayQueue::new(capacity.max(1)));
        let stop = Arc::new(AtomicBool::new(false));
        let (q, s) = (queue.clone(), stop.clone());
        let shown = path.display().to_string();
        let handle = std::thread::Builder::new()
            .name("skyloop-mcap".into())
            .spawn(move || drain(writer, channels, q, s, Duration::from_nanos(drain_period_ns)).map_err(|e| format!("{shown}: {e}")))
            .map_err(|e| format!("cannot start the recorder thread: {e}"))?;
        Ok(Recorder { queue, dropped: Arc::new(AtomicU64::new(0)), stop, handle: Some(handle), path: path.to_path_buf() })
    }

    /// Hands a record over; never blocks, never allocates. A full queue drops and counts it.
    #[inline]
    pub fn push(&self, r: CycleRecord) {
        if self.queue.push(r).is_err() {
            self.dropped.fetch_add(1, Ordering::Relaxed);
        }
    }

    /// Hands a record over, waiting while the queue is full: for loops that no
    /// clock paces (lockstep), where the writer sets the pace and nothing is dropped.
    pub fn push_waiting(&self, mut r: CycleRecord) {
        while let Err(back) = self.queue.push(r) {
            r = back;
            std::thread::yield_now();
        }
    }

    /// Records dropped so far.
    pub fn dropped(&self) -> u64 {
        self.dropped.load(Ordering::Relaxed)
    }

    /// Writes what is queued, closes the file and returns the counts.
    pub fn finish(mut self) -> Result<RecordStats, String> {
        self.stop.store(true, Ordering::Release);
        let written = match self.handle.take().map(|h| h.join()) {
            Some(Ok(r)) => r?,
            _ => return Err(format!("{}: the recorder thread panicked", self.path.display())),
        };
        Ok(RecordStats { written, dropped: self.dropped() })
    }
}

struct Channels {
    state: u16,
    sensors: u16,
    command: u16,
    timing: u16,
    take_up: u16,
}

fn schema(title: &str, fields: &[(&str, &str)]) -> Vec<u8> {
    let mut props = Map::new();
    for (name, kind) in fields {
        let v = match *kind {
            "array4" => json!({"type": "array", "items": {"type": "number"}, "minItems": 4, "maxItems": 4}),
            other => json!({ "type": other }),
        };
        props.insert((*name).to_string(), v);
    }
    let required: Vec<&str> = fields.iter().map(|f| f.0).collect();
    serde_json::to_vec(&json!({"$schema": "https://json-schema.org/draft/2020-12/schema", "title": title,
        "type": "object", "properties": props, "required": required}))
    .unwrap_or_default()
}

const STATE_FIELDS: [(&str, &str); 18] = [
    ("cycle", "integer"), ("time_s", "number"), ("heave_m", "number"), ("heave_rate_mps", "number"),
    ("pitch_rad", "number"), ("pitch_rate_radps", "number"), ("roll_rad", "number"), ("roll_rate_radps", "number"),
    ("yaw_rate_radps", "number"), ("heave_accel_mps2", "number"), ("pitch_accel_radps2", "number"),
    ("roll_accel_radps2", "number"), ("lateral_accel_mps2", "number"), ("wheel_m", "array4"),
    ("deflection_m", "array4"), ("damper_force_n", "array4"), ("tyre_force_n", "array4"), ("current_eff_a", "array4"),
];
const COMMAND_FIELDS: [(&str, &str); 6] = [
    ("cycle", "integer"), ("time_s", "number"), ("current_cmd_a", "array4"), ("answers_cycle", "integer"),
    ("controller_failsafe", "integer"), ("plant_failsafe", "boolean"),
];
const TAKE_UP_FIELDS: [(&str, &str); 9] = [
    ("cycle", "integer"), ("time_s", "number"), ("answers_cycle", "integer"), ("task_cycle", "integer"),
    ("e2e_latency_us", "number"), ("controller_exec_us", "number"), ("controller_wake_latency_us", "number"),
    ("current_cmd_a", "array4"), ("controller_failsafe", "integer"),
];
const TIMING_FIELDS: [(&str, &str); 11] = [
    ("cycle", "integer"), ("wake_latency_us", "number"), ("exec_us", "number"), ("e2e_latency_us", "number"),
    ("controller_exec_us", "number"), ("taken_up_answers_cycle", "integer"), ("taken_up_task_cycle", "integer"), ("controller_wake_latency_us", "number"), ("command_age_cycles", "integer"),
    ("deadline_miss", "boolean"), ("time_s", "number"),
];

impl Channels {
    fn add<W: std::io::Write + std::io::Seek>(w: &mut mcap::Writer<W>, run: &str) -> Result<Self, mcap::McapError> {
        let meta = std::collections::BTreeMap::from([("run".to_string(), run.to_string())]);
        let mut add = |topic: &str, title: &str, fields: &[(&str, &str)]| -> Result<u16, mcap::McapError> {
            let id = w.add_schema(title, "jsonschema", &schema(title, fields))?;
            w.add_channel(id, topic, "json", &meta)
        };
        let mut sensor_fields: Vec<(&str, &str)> = vec![("cycle", "integer"), ("time_s", "number"), ("valid", "integer")];
        sensor_fields.extend(Channel::ALL.iter().map(|c| (c.name(), "number")));
        Ok(Channels {
            state: add("/plant/state", "skyloop.PlantState", &STATE_FIELDS)?,
            sensors: add("/plant/sensors", "skyloop.SensorFrame", &sensor_fields)?,
            command: add("/controller/command", "skyloop.Command", &COMMAND_FIELDS)?,
            timing: add("/timing", "skyloop.Timing", &TIMING_FIELDS)?,
            take_up: add("/plant/take_up", "skyloop.TakeUp", &TAKE_UP_FIELDS)?,
        })
    }
}

/// Microseconds from nanoseconds; negative (none) becomes null.
fn us(ns: i64) -> Option<f64> {
    (ns >= 0).then(|| ns as f64 / 1e3)
}

#[derive(Serialize)]
struct StateMsg<'a> {
    cycle: u64,
    time_s: f64,
    heave_m: f64,
    heave_rate_mps: f64,
    pitch_rad: f64,
    pitch_rate_radps: f64,
    roll_rad: f64,
    roll_rate_radps: f64,
    yaw_rate_radps: f64,
    heave_accel_mps2: f64,
    pitch_accel_radps2: f64,
    roll_accel_radps2: f64,
    lateral_accel_mps2: f64,
    wheel_m: &'a [f64; 4],
    deflection_m: &'a [f64; 4],
    damper_force_n: &'a [f64; 4],
    tyre_force_n: &'a [f64; 4],
    current_eff_a: &'a [f64; 4],
}

struct SensorsMsg<'a>(&'a CycleRecord);

impl Serialize for SensorsMsg<'_> {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        use serde::ser::SerializeMap;
        let r = self.0;
        let mut m = s.serialize_map(Some(3 + CHANNELS))?;
        m.serialize_entry("cycle", &r.cycle)?;
        m.serialize_entry("time_s", &r.time_s)?;
        m.serialize_entry("valid", &r.sensors_valid)?;
        for (i, c) in Channel::ALL.iter().enumerate() {
            // JSON has no NaN: a NaN fault is written as null.
            let v = r.sensors[i];
            m.serialize_entry(c.name(), &v.is_finite().then_some(v))?;
        }
        m.end()
    }
}

#[derive(Serialize)]
struct CommandOut<'a> {
    cycle: u64,
    time_s: f64,
    current_cmd_a: &'a [f64; 4],
    answers_cycle: i64,
    controller_failsafe: u8,
    plant_failsafe: bool,
}

#[derive(Serialize)]
struct TakeUpMsg<'a> {
    cycle: u64,
    time_s: f64,
    answers_cycle: u64,
    task_cycle: Option<i64>,
    e2e_latency_us: f64,
    controller_exec_us: Option<f64>,
    controller_wake_latency_us: f64,
    current_cmd_a: &'a [f64; 4],
    controller_failsafe: u8,
}

#[derive(Serialize)]
struct TimingMsg {
    cycle: u64,
    time_s: f64,
    wake_latency_us: f64,
    exec_us: f64,
    e2e_latency_us: Option<f64>,
    controller_exec_us: Option<f64>,
    taken_up_answers_cycle: Option<i64>,
    taken_up_task_cycle: Option<i64>,
    controller_wake_latency_us: f64,
    command_age_cycles: u64,
    deadline_miss: bool,
}

fn write_record<W: std::io::Write + std::io::Seek>(
    w: &mut mcap::Writer<W>,
    ch: &Channels,
    r: &CycleRecord,
    seq: u32,
    take_up_seq: &mut u32,
    buf: &mut Vec<u8>,
) -> Result<(), String> {
    let log_time = (r.time_s * 1e9).round() as u64;
    let mut put_at = |channel_id: u16, sequence: u32, publish_time: u64, v: &dyn erased::Json| -> Result<(), String> {
        buf.clear();
        v.write(buf).map_err(|e| e.to_string())?;
        w.write_to_known_channel(&mcap::records::MessageHeader { channel_id, sequence, log_time, publish_time }, buf)
            .map_err(|e| e.to_string())
    };
    for t in &r.take_ups[..(r.take_ups_len as usize).min(MAX_TAKE_UPS)] {
        put_at(ch.take_up, *take_up_seq, t.taken_up_ns, &TakeUpMsg {
            cycle: r.cycle,
            time_s: r.time_s,
            answers_cycle: t.answers_cycle,
            task_cycle: (t.task_cycle >= 0).then_some(t.task_cycle),
            e2e_latency_us: t.e2e_latency_ns as f64 / 1e3,
            controller_exec_us: us(t.controller_exec_ns),
            controller_wake_latency_us: t.controller_wake_latency_ns as f64 / 1e3,
            current_cmd_a: &t.current_cmd_a,
            controller_failsafe: t.controller_failsafe,
        })?;
        *take_up_seq = take_up_seq.wrapping_add(1);
    }
    let mut put = |channel_id: u16, v: &dyn erased::Json| put_at(channel_id, seq, r.wall_ns, v);
    put(ch.state, &StateMsg {
        cycle: r.cycle,
        time_s: r.time_s,
        heave_m: r.body[0],
        heave_rate_mps: r.body[1],
        pitch_rad: r.body[2],
        pitch_rate_radps: r.body[3],
        roll_rad: r.body[4],
        roll_rate_radps: r.body[5],
        yaw_rate_radps: r.body[6],
        heave_accel_mps2: r.accel[0],
        pitch_accel_radps2: r.accel[1],
        roll_accel_radps2: r.accel[2],
        lateral_accel_mps2: r.accel[3],
        wheel_m: &r.wheel_m,
        deflection_m: &r.deflection_m,
        damper_force_n: &r.damper_force_n,
        tyre_force_n: &r.tyre_force_n,
        current_eff_a: &r.current_eff_a,
    })?;
    put(ch.sensors, &SensorsMsg(r))?;
    put(ch.command, &CommandOut {
        cycle: r.cycle,
        time_s: r.time_s,
        current_cmd_a: &r.current_cmd_a,
        answers_cycle: r.command_cycle,
        controller_failsafe: r.controller_failsafe,
        plant_failsafe: r.plant_failsafe,
    })?;
    put(ch.timing, &TimingMsg {
        cycle: r.cycle,
        time_s: r.time_s,
        wake_latency_us: r.wake_latency_ns as f64 / 1e3,
        exec_us: r.exec_ns as f64 / 1e3,
        e2e_latency_us: us(r.e2e_latency_ns),
        controller_exec_us: us(r.controller_exec_ns),
        taken_up_answers_cycle: (r.taken_up_cycle >= 0).then_some(r.taken_up_cycle),
        taken_up_task_cycle: (r.taken_up_task_cycle >= 0).then_some(r.taken_up_task_cycle),
        controller_wake_latency_us: r.controller_wake_latency_ns as f64 / 1e3,
        command_age_cycles: r.command_age_cycles,
        deadline_miss: r.deadline_miss,
    })
}

/// Serialising any of the message structs through one closure.
mod erased {
    pub trait Json {
        fn write(&self, buf: &mut Vec<u8>) -> serde_json::Result<()>;
    }
    impl<T: serde::Serialize> Json for T {
        fn write(&self, buf: &mut Vec<u8>) -> serde_json::Result<()> {
            serde_json::to_writer(buf, self)
        }
    }
}

fn drain(
    mut w: mcap::Writer<BufWriter<File>>,
    ch: Channels,
    q: Arc<ArrayQueue<CycleRecord>>,
    stop: Arc<AtomicBool>,
    period: Duration,
) -> Result<u64, String> {
    let mut written = 0u64;
    let mut take_up_seq = 0u32;
    let mut buf = Vec::with_capacity(4096);
    let mut last_flush = Instant::now();
    loop {
        let stopping = stop.load(Ordering::Acquire);
        while let Some(r) = q.pop() {
            write_record(&mut w, &ch, &r, written as u32, &mut take_up_seq, &mut buf)?;
            written += 1;
        }
        if stopping {
            break;
        }
        if last_flush.elapsed() >= Duration::from_secs(1) {
            // Close the open chunk so a killed run keeps everything up to here.
            w.flush().map_err(|e| e.to_string())?;
            last_flush = Instant::now();
        }
        std::thread::sleep(period);
    }
    w.finish().map_err(|e| e.to_string())?;
    Ok(written)
}
