//! The two processes of a run, the plant node and the controller node: the
//! shells around the loops of [`crate::closed_loop`]. A shell loads the
//! schedule, sets up the process (results folder, signals, real time, the
//! run's services), opens the transport, waits for the supervisor's start,
//! runs its loop and writes its result. Each node can also run alone against
//! the other side on a bench (`--standalone`).

pub mod bus;
pub mod controller;
pub mod ecu;
pub mod held;
pub mod link;
pub mod plant;
pub mod watch;

use std::path::{Path, PathBuf};

use crate::error::{Result, RunError};
use serde::Serialize;
use skyloop_schedule::limits::START_TIMEOUT_NS;
use skyloop_schedule::Schedule;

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
    /// Held by a session (`skyloop.Session(mode="lockstep")`): the plant
    /// runs each cycle only once the session grants it ([`held`]), and the
    /// controller takes the session's calibrations.
    pub held: bool,
}

/// Which node a shell is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Role {
    /// The plant node.
    Plant,
    /// The controller node.
    Controller,
}

impl Role {
    /// Its name in notes and in the services' node name.
    pub fn name(self) -> &'static str {
        match self {
            Role::Plant => "plant",
            Role::Controller => "controller",
        }
    }

    /// Its number in heartbeats (`HeartbeatMsg::PLANT` or `CONTROLLER`).
    pub fn heartbeat_node(self) -> u32 {
        use skyloop_io::messages::HeartbeatMsg;
        match self {
            Role::Plant => HeartbeatMsg::PLANT,
            Role::Controller => HeartbeatMsg::CONTROLLER,
        }
    }
}

/// What each node sets up the same way before its loop.
pub struct Shell {
    /// Which node.
    pub role: Role,
    /// The schedule it runs.
    pub schedule: Schedule,
    /// The run's iceoryx2 services.
    pub link: skyloop_io::shm::Link,
    /// What set-up could not do, each said once (and printed).
    pub notes: Vec<String>,
    /// The scheduling policy the loop will run under.
    pub policy: crate::rt::SchedPolicy,
    /// Started without a supervisor.
    pub standalone: bool,
}

impl Shell {
    /// The start-up both nodes share: the schedule, the results folder, stop
    /// signals, death with the supervisor, the run's services, then real-time
    /// set-up (realtime mode, the node's task). `prepare` refuses a schedule
    /// this node cannot run, or makes what the node needs of it (its task),
    /// before anything is set up. The lockstep CPU ([`pin_lockstep`]) comes
    /// later, once the node's own threads (the recorder) are started, so
    /// they keep the others.
    pub fn open<T>(
        args: &NodeArgs,
        role: Role,
        prepare: impl FnOnce(&Schedule) -> Result<T>,
    ) -> Result<(Shell, T)> {
        let schedule = Schedule::load(&args.schedule)?;
        let prepared = prepare(&schedule)?;
        std::fs::create_dir_all(&args.out).map_err(RunError::io(&args.out, "create"))?;
        crate::rt::handle_stop_signals();
        if !args.standalone {
            crate::rt::die_with_parent();
        }
        let link = skyloop_io::shm::Link::open(&args.run_id, &format!("skyloop-{}", role.name()))?;
        let task = match role {
            Role::Plant => schedule.realtime.plant,
            Role::Controller => schedule.realtime.controller,
        };
        let setup = (schedule.run.mode == skyloop_schedule::Mode::Realtime)
            .then(|| crate::rt::make_realtime(task.priority, task.cpu));
        let notes = setup.as_ref().map(|s| s.notes.clone()).unwrap_or_default();
        for n in &notes {
            eprintln!("{}: {n}", role.name());
        }
        let policy = crate::rt::SchedPolicy::of(setup.as_ref());
        Ok((
            Shell {
                role,
                schedule,
                link,
                notes,
                policy,
                standalone: args.standalone,
            },
            prepared,
        ))
    }

    /// The loop's start on the monotonic clock: the supervisor's, or `lead_ns`
    /// from now when standalone; `None` when the supervisor stopped the run first.
    pub fn start_ns(
        &self,
        control: &skyloop_io::shm::Sub<skyloop_io::messages::ControlMsg>,
        beat: &skyloop_io::shm::Pub<skyloop_io::messages::HeartbeatMsg>,
        lead_ns: u64,
    ) -> Result<Option<u64>> {
        if self.standalone {
            return Ok(Some(crate::rt::now_ns() + lead_ns));
        }
        wait_for_start(control, beat, self.role.heartbeat_node())
    }
}

/// Writes a node's result file whole: under a temporary name, then renamed, so
/// that no reader ever sees half of it.
///
/// On a full disk it gives up the folder's [`RESERVE_FILE`] and tries once more,
/// so that a run the recording filled still leaves its results.
pub fn write_result(path: &Path, value: &impl Serialize) -> Result<()> {
    let text = serde_json::to_string_pretty(value).map_err(|source| RunError::Json {
        path: path.to_path_buf(),
        source,
    })? + "\n";
    let tmp = path.with_extension("json.tmp");
    let write = || std::fs::write(&tmp, &text).and_then(|_| std::fs::rename(&tmp, path));
    match write() {
        Err(e)
            if e.raw_os_error() == Some(libc::ENOSPC)
                && path.parent().is_some_and(give_up_reserve) =>
        {
            write()
        }
        other => other,
    }
    .map_err(|e| {
        let _ = std::fs::remove_file(&tmp);
        RunError::io(&tmp, "write")(e)
    })
}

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

/// Adds to a node's notes (and prints) what was loaded for its FMU before
/// its code: Python's library for a pythonfmu FMU.
pub fn note_fmu_host(role: Role, notes: &mut Vec<String>) {
    for n in skyloop_fmu::host::notes() {
        if !notes.contains(&n) {
            eprintln!("{}: {n}", role.name());
            notes.push(n);
        }
    }
}

/// Removes the reserve from `folder`; whether there was one.
pub fn give_up_reserve(folder: &Path) -> bool {
    std::fs::remove_file(folder.join(RESERVE_FILE)).is_ok()
}

/// A node's decision file with room for `capacity` records; where it cannot
/// be made (a full disk), a note says so and the run goes on without it.
pub fn decision_log<R: crate::decisions::Record>(
    path: &Path,
    capacity: u64,
    notes: &mut Vec<String>,
) -> crate::decisions::DecisionLog<R> {
    match crate::decisions::DecisionLog::create(path, capacity) {
        Ok(log) => log,
        Err(e) => {
            // Without its inputs a run still replays, but for a frame the link mixed.
            let lost = if path.ends_with(crate::decisions::INPUTS_FILE) {
                "an input the link mixed cannot be replayed"
            } else {
                "this run cannot be replayed"
            };
            let note = format!("decisions: {e}; {lost}");
            eprintln!("{note}");
            notes.push(note);
            crate::decisions::DecisionLog::none(path)
        }
    }
}

/// Sends a heartbeat of `node` (`HeartbeatMsg::PLANT` or `CONTROLLER`).
#[inline]
pub fn heartbeat(
    port: &skyloop_io::shm::Pub<skyloop_io::messages::HeartbeatMsg>,
    node: u32,
    state: u32,
    cycle: u64,
    p99_us: f64,
    misses: u64,
) {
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
/// the two waiting nodes and stalled the pair for a scheduler tick (the book's
/// performance history has the figures).
/// Returns whether the CPU is shared; a failure to pin becomes a note.
pub fn pin_lockstep(schedule: &Schedule, role: &str, notes: &mut Vec<String>) -> bool {
    if schedule.run.mode != skyloop_schedule::Mode::Lockstep {
        return false;
    }
    let Some(cpu) = schedule
        .run
        .lockstep_cpu
        .or(schedule.realtime.plant.cpu)
        .or_else(crate::rt::last_allowed_cpu)
    else {
        return false;
    };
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
