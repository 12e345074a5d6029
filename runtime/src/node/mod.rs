//! The two processes of a run: the plant node and the controller node. Each can
//! also run alone against the other side on a bench (`--standalone`).

pub mod bus;
pub mod controller;
pub mod link;
pub mod pacing;
pub mod plant;
pub mod watch;

use std::path::{Path, PathBuf};

use crate::error::{Result, RunError};
use serde::{Deserialize, Serialize};

/// What both nodes are started with. Everything else, pacing and transport
/// included, is in the (resolved) schedule.
#[derive(Debug, Clone)]
pub struct NodeArgs {
    /// The schedule: the supervisor's resolved one, or any schedule with `standalone`.
    pub schedule: PathBuf,
    /// The run id that scopes the iceoryx2 services.
    pub run_id: String,
    /// Folder for results.
    pub out: PathBuf,
    /// Start at once instead of waiting for a supervisor.
    pub standalone: bool,
}

/// What each node sets up the same way before its loop.
pub struct StartUp {
    /// The run's iceoryx2 services.
    pub link: skyloop_io::shm::Link,
    /// What set-up could not do, each said once (and printed).
    pub notes: Vec<String>,
    /// The scheduling policy the loop will run under.
    pub policy: crate::rt::SchedPolicy,
}

/// The start-up both nodes share: the results folder, stop signals, death
/// with the supervisor, the run's services, then real-time set-up (realtime
/// mode, the node's `task`). `role` names the node in notes and in the
/// services' node name. The lockstep CPU ([`pin_lockstep`]) comes later, once
/// the node's own threads (the recorder) are started, so they keep the others.
pub fn start_up(args: &NodeArgs, schedule: &crate::schedule::Schedule, role: &'static str, task: crate::schedule::Task) -> Result<StartUp> {
    std::fs::create_dir_all(&args.out).map_err(RunError::io(&args.out, "create"))?;
    crate::rt::handle_stop_signals();
    if !args.standalone {
        crate::rt::die_with_parent();
    }
    let link = skyloop_io::shm::Link::open(&args.run_id, &format!("skyloop-{role}"))?;
    let setup = (schedule.run.mode == crate::schedule::Mode::Realtime).then(|| crate::rt::make_realtime(task.priority, task.cpu));
    let notes = setup.as_ref().map(|s| s.notes.clone()).unwrap_or_default();
    for n in &notes {
        eprintln!("{role}: {n}");
    }
    let policy = crate::rt::SchedPolicy::of(setup.as_ref());
    Ok(StartUp { link, notes, policy })
}

/// Writes a node's result file whole: under a temporary name, then renamed, so
/// that no reader ever sees half of it.
///
/// On a full disk it gives up the folder's [`RESERVE_FILE`] and tries once more,
/// so that a run the recording filled still leaves its results.
pub fn write_result(path: &Path, value: &impl Serialize) -> Result<()> {
    let text = serde_json::to_string_pretty(value).map_err(|source| RunError::Json { path: path.to_path_buf(), source })? + "\n";
    let tmp = path.with_extension("json.tmp");
    let write = || std::fs::write(&tmp, &text).and_then(|_| std::fs::rename(&tmp, path));
    match write() {
        Err(e) if e.raw_os_error() == Some(libc::ENOSPC) && path.parent().is_some_and(give_up_reserve) => write(),
        other => other,
    }
    .map_err(|e| {
        let _ = std::fs::remove_file(&tmp);
        RunError::io(&tmp, "write")(e)
    })
}

/// How long the nodes may take to report ready, and a node to see the start.
pub const START_TIMEOUT_NS: u64 = 30_000_000_000;

/// A node's heartbeat while it runs: every this many cycles (plant) or activations (controller).
pub const HEARTBEAT_EVERY: u64 = 100;

/// A file of zeros the supervisor writes into the output folder at the start,
/// given up when a result cannot be written for want of space: the space of
/// three result files and the summary, with room to spare.
pub const RESERVE_FILE: &str = ".reserve";

/// The reserve's size: result files are a few kB each.
pub const RESERVE_BYTES: usize = 256 * 1024;

/// Writes the reserve into `folder` (real zeros, not a sparse file, so the space is taken).
pub fn take_reserve(folder: &Path) -> Result<()> {
    let path = folder.join(RESERVE_FILE);
    std::fs::write(&path, vec![0u8; RESERVE_BYTES]).map_err(RunError::io(&path, "write"))
}

/// Removes the reserve from `folder`; whether there was one.
pub fn give_up_reserve(folder: &Path) -> bool {
    std::fs::remove_file(folder.join(RESERVE_FILE)).is_ok()
}

/// A node's decision file with room for `capacity` records; where it cannot
/// be made (a full disk), a note says so and the run goes on without it.
pub fn decision_log<R: crate::decisions::Record>(path: &Path, capacity: u64, notes: &mut Vec<String>) -> crate::decisions::DecisionLog<R> {
    match crate::decisions::DecisionLog::create(path, capacity) {
        Ok(log) => log,
        Err(e) => {
            let note = format!("decisions: {e}; this run cannot be replayed");
            eprintln!("{note}");
            notes.push(note);
            crate::decisions::DecisionLog::none(path)
        }
    }
}

/// Whether both nodes' waits sleep on iceoryx2 events: a frame-triggered
/// controller over shared memory in real time (lockstep spins, which is faster).
pub fn sleeps_on_events(schedule: &crate::schedule::Schedule) -> bool {
    use crate::schedule::{ControllerKind, Mode, Transport, Trigger};
    schedule.run.mode == Mode::Realtime
        && schedule.run.transport == Transport::Shm
        && schedule.realtime.controller_trigger == Trigger::Frame
        && schedule.controller != ControllerKind::Passive
}

/// A notable moment of a run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Event {
    /// Plant cycle.
    pub cycle: u64,
    /// Simulated time (s).
    pub time_s: f64,
    /// What happened.
    pub what: String,
}

/// Sends a heartbeat of `node` (`HeartbeatMsg::PLANT` or `CONTROLLER`).
#[inline]
pub fn heartbeat(port: &skyloop_io::shm::Pub<skyloop_io::messages::HeartbeatMsg>, node: u32, state: u32, cycle: u64, p99_us: f64, misses: u64) {
    use skyloop_io::messages::HeartbeatMsg;
    let msg = HeartbeatMsg {
        node,
        state,
        cycle,
        pid: std::process::id(),
        reserved: 0,
        p99_wake_latency_ns: (p99_us * 1e3) as u64,
        deadline_misses: misses,
    };
    let _ = crate::alloc_count::in_transport(|| skyloop_io::shm::send(port, msg));
}

/// In lockstep, pins the calling thread to the CPU that the plant and the
/// controller share: `run.lockstep_cpu`, `realtime.plant.cpu`, or else the last CPU the process may
/// use. The two alternate (one waits while the other steps), so one CPU holds
/// both at no cost, and the recorder and the rest of the machine keep the
/// others. Left to the scheduler on two cores, the recorder preempted one of
/// the two waiting nodes and stalled the pair for a scheduler tick: half of a
/// lockstep run went in such stalls (e2e p999 1.2 ms against p50 3.5 us).
/// Returns whether the CPU is shared; a failure to pin becomes a note.
pub fn pin_lockstep(schedule: &crate::schedule::Schedule, role: &str, notes: &mut Vec<String>) -> bool {
    if schedule.run.mode != crate::schedule::Mode::Lockstep {
        return false;
    }
    let Some(cpu) = schedule.run.lockstep_cpu.or(schedule.realtime.plant.cpu).or_else(crate::rt::last_allowed_cpu) else { return false };
    match crate::rt::pin_thread(cpu) {
        Ok(()) => true,
        Err(e) => {
            notes.push(format!("{role}: cannot pin to CPU {cpu} for lockstep ({e}); the nodes spin on their own CPUs"));
            false
        }
    }
}

/// Announces readiness until the supervisor's start arrives; returns its time base,
/// or `None` when the supervisor stopped the run first.
pub fn wait_for_start(
    control: &skyloop_io::shm::Sub<skyloop_io::messages::ControlMsg>,
    beat: &skyloop_io::shm::Pub<skyloop_io::messages::HeartbeatMsg>,
    node: u32,
) -> Result<Option<u64>> {
    use skyloop_io::messages::{ControlMsg, HeartbeatMsg};
    let give_up = crate::rt::now_ns() + START_TIMEOUT_NS;
    loop {
        heartbeat(beat, node, HeartbeatMsg::READY, 0, 0.0, 0);
        if let Some(c) = skyloop_io::shm::latest(control) {
            match c.command {
                // ALIVE follows START with the same time base: either starts the node.
                ControlMsg::START | ControlMsg::ALIVE => return Ok(Some(c.start_ns)),
                ControlMsg::STOP => return Ok(None),
                _ => {}
            }
        }
        if crate::rt::now_ns() > give_up || crate::rt::stop_requested() {
            return Err(RunError::NoStart);
        }
        // Short: a lockstep start is 2 ms ahead.
        std::thread::sleep(std::time::Duration::from_micros(500));
    }
}

/// The command message that answers frame `m` with `cmd`: from the
/// controller node, or from the in-process link (whose timing is all 0).
#[inline]
pub(crate) fn command_msg(cmd: &skyloop_controller::Command, m: &skyloop_io::messages::SensorMsg, task_cycle: u64, sent_ns: u64, wake_latency_ns: i64, exec_ns: u64) -> skyloop_io::messages::CommandMsg {
    skyloop_io::messages::CommandMsg {
        cycle: m.cycle,
        sensor_published_ns: m.published_ns,
        sent_ns,
        wake_latency_ns,
        exec_ns,
        task_cycle,
        current_cmd_a: cmd.current_cmd_a,
        desired_force_n: cmd.desired_force_n,
        gains: cmd.gains,
        failsafe: skyloop_core::failsafe::wire_number(cmd.failsafe.map(|f| f.code())),
        wire_counter: 0,
        calibration: 0, wire_index: 0,
    }
}
