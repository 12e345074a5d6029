//! The supervisor of a run: resolves the schedule once and writes it into the
//! run folder, spawns the plant and the controller as processes of their own
//! (`skyloop plant-node`, `skyloop controller-node`) on that file, waits until
//! both report ready over iceoryx2, starts them on a common time base, watches
//! them, and collects their results into `summary.json`. A controller that dies
//! is reported with its exit status while the plant goes on under its
//! fail-safe; the summary then says the run degraded.

use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use crate::error::{Result, RunError};
use std::sync::atomic::{AtomicU64, Ordering};
use serde::{Deserialize, Serialize};
use skyloop_io::messages::{ControlMsg, HeartbeatMsg};
use skyloop_io::shm::{send, Link};

use crate::node::controller::ControllerResult;
use crate::node::plant::PlantResult;
use crate::node::Event;
use crate::ride::Ride;
use crate::rt::now_ns;
use crate::schedule::limits::PLANT_STEP_S;
use crate::schedule::{ControllerKind, Override, RunOptions, Schedule, Transport};
use crate::timing::Stats;

/// What to run.
#[derive(Debug, Clone)]
pub struct RunRequest {
    /// The schedule file.
    pub schedule: PathBuf,
    /// Overrides of its keys.
    pub overrides: Vec<Override>,
    /// Pacing, transport, interface, length: replaces the schedule's `[run]`
    /// table when given (a suite's case); `None` keeps the schedule's, with any
    /// `run.*` overrides (`skyloop run`'s flags).
    pub run: Option<RunOptions>,
    /// The run folder (default out/run/<schedule name>).
    pub out: Option<PathBuf>,
    /// Show the live cycle count on a terminal (off when runs go in parallel).
    pub live: bool,
}

/// `summary.json` of a run.
#[derive(Debug, Serialize)]
pub struct RunSummary {
    /// The schedule file.
    pub schedule: String,
    /// realtime or lockstep.
    pub mode: &'static str,
    /// The controller.
    pub controller: String,
    /// The run id scoping the services.
    pub run_id: String,
    /// Simulated time (s).
    pub duration_s: f64,
    /// Plant cycles run.
    pub cycles: u64,
    /// Cycles the controller's fail-safe held the passive current.
    pub failsafe_cycles: u64,
    /// Cycles the plant's own fail-safe held it (controller silent, link bad).
    pub plant_failsafe_cycles: u64,
    /// The machine's own wake-up latency, measured just before a realtime run.
    pub floor: Option<Floor>,
    /// Ride figures.
    pub ride: Ride,
    /// Timing.
    pub timing: Timing,
    /// The recording.
    pub recording: Recording,
    /// Start-up, loop and shutdown times (null when the loop never ran).
    pub phases: Option<Phases>,
    /// Whether the run degraded (a process died, the fail-safe engaged, it stopped early).
    pub degraded: bool,
    /// Why.
    pub degraded_reasons: Vec<String>,
    /// A signal (Ctrl-C, SIGTERM) stopped the run before its end.
    pub interrupted: bool,
    /// The plant's state went non-finite: the cycle and the field.
    pub non_finite: Option<String>,
    /// Events, in cycle order.
    pub events: Vec<Event>,
    /// How each process ended.
    pub processes: Processes,
    /// shm or can.
    pub transport: Transport,
    /// With CAN: what each end received and refused.
    pub can: Option<CanSummary>,
}

/// The `floor` block: the machine's wake-up latency at the plant's period,
/// priority and CPU, measured the same minute as the run.
#[derive(Debug, Clone, Copy, Serialize, serde::Deserialize)]
pub struct Floor {
    /// How long it was probed (s).
    pub duration_s: f64,
    /// Its wake-up latency.
    pub wake_latency_us: Stats,
}

/// The `can` block.
#[derive(Debug, Serialize)]
pub struct CanSummary {
    /// The interface.
    pub iface: String,
    /// Bus load of skyloop's traffic (0 to 1).
    pub bus_load: f64,
    /// Frames refused or missing at either end: corrupt, repeated, lost, stale, unmatched, timeouts.
    pub link_errors: u64,
    /// Counters of the plant's receiver (commands) and sender.
    pub plant: Option<skyloop_io::can::e2e::LinkCounters>,
    /// Counters of the controller's receiver (sensor frames) and sender.
    pub controller: Option<skyloop_io::can::e2e::LinkCounters>,
}

/// The `timing` block.
#[derive(Debug, Serialize)]
pub struct Timing {
    /// Plant wake-up latency.
    pub wake_latency_us: Stats,
    /// Controller wake-up latency.
    pub controller_wake_latency_us: Stats,
    /// Sensor frame published to command taken up by the plant.
    pub e2e_latency_us: Stats,
    /// Execution time per task.
    pub exec_us: ExecTimes,
    /// Age of the applied command (cycles).
    pub command_age_cycles: Stats,
    /// Plant cycles.
    pub cycles: u64,
    /// Cycles that ran past their period.
    pub overruns: u64,
    /// Commands that missed their deadline.
    pub deadline_misses: u64,
    /// Controller wake-ups skipped because its previous cycle ran past them.
    pub controller_skipped_periods: u64,
    /// Commands refused because they answer no frame the plant sent.
    pub unmatched_commands: u64,
    /// The plant's scheduling policy.
    pub sched_policy: crate::rt::SchedPolicy,
    /// The controller's scheduling policy (none without a controller process).
    pub controller_sched_policy: Option<crate::rt::SchedPolicy>,
    /// skyloop's own allocations in the real-time loops after start: plant, controller.
    pub rt_allocations: [u64; 2],
    /// Allocations inside iceoryx2 in those loops: plant, controller.
    pub transport_allocations: [u64; 2],
}

/// Execution times per task.
#[derive(Debug, Serialize)]
pub struct ExecTimes {
    /// The plant task.
    pub plant: Stats,
    /// The controller task.
    pub controller: Stats,
}

/// The `recording` block.
#[derive(Debug, Serialize)]
pub struct Recording {
    /// The MCAP file (null when recording is off).
    pub file: Option<String>,
    /// full, preview or off.
    pub mode: &'static str,
    /// protobuf or json.
    pub encoding: &'static str,
    /// The topics recorded.
    pub topics: Vec<&'static str>,
    /// One cycle in this many is recorded.
    pub every_cycles: u32,
    /// The file's size (bytes).
    pub bytes: u64,
    /// Records written.
    pub records: u64,
    /// Of those, the records in chunks known complete: at least what the file gives back after a
    /// failed or killed recording (`skyloop mcap-recover` makes such a file whole).
    pub records_kept: u64,
    /// Why the recording failed, naming the file.
    pub error: Option<String>,
    /// Records dropped for a full queue.
    pub dropped: u64,
    /// Command take-ups beyond what one cycle's record holds, not on `/plant/take_up`.
    pub take_ups_unrecorded: u64,
}

/// Where a run's time went, from the supervisor's start to its summary.
#[derive(Debug, Serialize, Deserialize, Clone, Copy, PartialEq)]
pub struct Phases {
    /// From the supervisor's start to the first cycle, beyond the planned lead (ms).
    pub startup_ms: f64,
    /// The planned lead between the start command and the first cycle (ms).
    pub lead_ms: f64,
    /// The loop, first cycle to last (s).
    pub loop_s: f64,
    /// From the last cycle to the summary (ms).
    pub shutdown_ms: f64,
    /// The whole: the supervisor's start to its summary (s).
    pub wall_s: f64,
}

/// The lead of a real-time start: every node must have the time base before it.
pub const REALTIME_LEAD_NS: u64 = 100_000_000;

/// The lead of a lockstep start.
pub const LOCKSTEP_LEAD_NS: u64 = 2_000_000;

/// How the processes ended.
#[derive(Debug, Serialize, Default)]
pub struct Processes {
    /// The plant.
    pub plant: Option<ProcessEnd>,
    /// The controller.
    pub controller: Option<ProcessEnd>,
}

/// One process's end.
#[derive(Debug, Serialize, Clone)]
pub struct ProcessEnd {
    /// Its pid.
    pub pid: u32,
    /// Its exit status as the OS reports it (`exit status: 0`, `signal: 9 (SIGKILL)`).
    pub status: String,
    /// It exited with code 0.
    pub success: bool,
}

fn spawn(role: &'static str, resolved: &Path, run_id: &str, out: &Path) -> Result<Child> {
    let exe = std::env::current_exe().map_err(|source| RunError::Spawn { role, source })?;
    Command::new(exe)
        .arg(role)
        .arg(resolved)
        .arg("--run-id")
        .arg(run_id)
        .arg("--out")
        .arg(out)
        .stdin(Stdio::null())
        .spawn()
        .map_err(|source| RunError::Spawn { role, source })
}

fn ended(child: &mut Child) -> Option<ProcessEnd> {
    match child.try_wait() {
        Ok(Some(status)) => Some(ProcessEnd { pid: child.id(), status: status.to_string(), success: status.success() }),
        _ => None,
    }
}

fn wait_end(child: &mut Child, within: Duration) -> ProcessEnd {
    let until = Instant::now() + within;
    while Instant::now() < until {
        if let Some(e) = ended(child) {
            return e;
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    let _ = child.kill();
    let status = child.wait().map(|s| s.to_string()).unwrap_or_else(|e| e.to_string());
    ProcessEnd { pid: child.id(), status: format!("{status} (killed by the supervisor after {within:?})"), success: false }
}

/// Runs a schedule: returns its summary and the run folder, where
/// `summary.json` has been written.
pub fn run(req: &RunRequest) -> Result<(RunSummary, PathBuf)> {
    let called_ns = now_ns();
    let resolved = Schedule::resolve(&req.schedule, &req.overrides, req.run.clone())?;
    let schedule = &resolved.schedule;
    let kind = schedule.controller;
    let out = req.out.clone().unwrap_or_else(|| PathBuf::from("out/run").join(&schedule.name));
    std::fs::create_dir_all(&out).map_err(RunError::io(&out, "create"))?;
    let _lock = lock_out(&out)?;
    for stale in ["plant.json", "controller.json", "summary.json", "run.mcap"] {
        let _ = std::fs::remove_file(out.join(stale));
    }
    crate::node::take_reserve(&out)?;
    let _reserve = Reserve(out.clone());
    let resolved_path = resolved.write(&out)?;
    let rt = &schedule.realtime;
    let floor = (schedule.run.mode == crate::schedule::Mode::Realtime && rt.floor_s > 0.0).then(|| Floor {
        duration_s: rt.floor_s,
        wake_latency_us: crate::rt::wake_floor(rt.plant.period_ns, rt.plant.priority, rt.plant.cpu, rt.floor_s).stats_us(),
    });
    let run_id = new_run_id();
    let link = Link::open(&run_id, "skyloop-supervisor")?;
    if link.cleaned_dead_nodes > 0 {
        eprintln!("run: removed the resources of {} dead node(s) of earlier runs", link.cleaned_dead_nodes);
    }
    let ports = link.supervisor_ports()?;
    // Ctrl-C stops the nodes through run control, and the summary is still written.
    crate::rt::handle_stop_signals();
    let mut plant = spawn("plant-node", &resolved_path, &run_id, &out)?;
    let mut controller = if kind != ControllerKind::Passive { Some(spawn("controller-node", &resolved_path, &run_id, &out)?) } else { None };
    crate::node::write_result(&out.join("pids.json"), &serde_json::json!({"plant": plant.id(), "controller": controller.as_ref().map(|c| c.id())}))?;

    // Both ready, then a common start 100 ms ahead.
    let mut ready = [false, controller.is_none()];
    let give_up = Instant::now() + Duration::from_nanos(crate::node::START_TIMEOUT_NS);
    while !(ready[0] && ready[1]) {
        while let Ok(Some(h)) = ports.heartbeat.receive() {
            if h.state == HeartbeatMsg::READY {
                ready[(h.node == HeartbeatMsg::CONTROLLER) as usize] = true;
            }
        }
        if let Some(e) = ended(&mut plant) {
            if let Some(c) = controller.as_mut() {
                let _ = c.kill();
            }
            return Err(RunError::EndedBeforeStart { role: "plant", status: e.status });
        }
        if let Some(e) = controller.as_mut().and_then(ended) {
            let _ = plant.kill();
            return Err(RunError::EndedBeforeStart { role: "controller", status: e.status });
        }
        if Instant::now() > give_up {
            let _ = plant.kill();
            if let Some(c) = controller.as_mut() {
                let _ = c.kill();
            }
            return Err(RunError::NotReady { plant: ready[0], controller: ready[1] });
        }
        std::thread::sleep(Duration::from_millis(2));
    }
    // Real-time loops start together on a common time base, far enough ahead
    // for every node to have seen it; lockstep loops pace each other and need
    // only the message's way there.
    let lead_ns = if schedule.run.mode == crate::schedule::Mode::Realtime { REALTIME_LEAD_NS } else { LOCKSTEP_LEAD_NS };
    let start_ns = now_ns() + lead_ns;
    let _ = send(&ports.control, ControlMsg { command: ControlMsg::START, reserved: 0, start_ns });

    let live = req.live && std::io::stderr().is_terminal();
    let planned = schedule.cycles();
    let mut processes = Processes::default();
    let mut stop_sent = false;
    let mut last_plant_cycle = 0;
    let lockstep = schedule.run.mode == crate::schedule::Mode::Lockstep;
    // Lockstep never goes on without a node: one that ends or falls silent stops the run with an error.
    let mut lockstep_abort: Option<String> = None;
    let silence_ns = schedule.run.lockstep_silence_ns();
    let mut plant_heard_ns = now_ns();
    let stop = |ports: &skyloop_io::shm::SupervisorPorts| {
        let _ = send(&ports.control, ControlMsg { command: ControlMsg::STOP, reserved: 0, start_ns: 0 });
    };
    let plant_end = loop {
        if crate::rt::stop_requested() && !stop_sent {
            stop_sent = true;
            stop(&ports);
        }
        if !stop_sent {
            // The nodes take a silent supervisor for dead.
            // With the time base, for a node that looks after START was overtaken.
            let _ = send(&ports.control, ControlMsg { command: ControlMsg::ALIVE, reserved: 0, start_ns });
        }
        let mut newest_plant = None;
        while let Ok(Some(h)) = ports.heartbeat.receive() {
            if h.node == HeartbeatMsg::PLANT {
                newest_plant = Some(*h);
            }
        }
        if let Some(h) = newest_plant {
            last_plant_cycle = h.cycle;
            plant_heard_ns = now_ns();
            if live {
                eprint!(
                    "\r  cycle {:>8}/{planned}  p99 wake {:>7.1} us  misses {:>5}",
                    h.cycle,
                    h.p99_wake_latency_ns as f64 / 1e3,
                    h.deadline_misses
                );
            }
        }
        if processes.controller.is_none() {
            if let Some(e) = controller.as_mut().and_then(ended) {
                if !e.success {
                    eprintln!("\nrun: the controller process (pid {}) ended: {}", e.pid, e.status);
                }
                // One the supervisor stopped (a signal) ended as asked.
                if lockstep && lockstep_abort.is_none() && !stop_sent {
                    lockstep_abort = Some(format!("the controller process (pid {}) ended during the run: {}", e.pid, e.status));
                    stop_sent = true;
                    stop(&ports);
                }
                processes.controller = Some(e);
            }
        }
        if let Some(e) = ended(&mut plant) {
            break e;
        }
        if lockstep && lockstep_abort.is_none() && now_ns().saturating_sub(plant_heard_ns) > silence_ns {
            // The plant says it is alive even while it waits: silence means it is stopped or stuck.
            lockstep_abort = Some(format!("the plant process (pid {}) was silent for {:.1} s (run.lockstep_silence_s)", plant.id(), silence_ns as f64 * 1e-9));
            stop(&ports);
            break wait_end(&mut plant, Duration::from_secs(5));
        }
        std::thread::sleep(Duration::from_millis(if lockstep { 2 } else { 20 }));
    };
    if live {
        eprintln!();
    }
    let _ = send(&ports.control, ControlMsg { command: ControlMsg::STOP, reserved: 0, start_ns: 0 });
    if processes.controller.is_none() {
        if let Some(c) = controller.as_mut() {
            processes.controller = Some(wait_end(c, Duration::from_secs(5)));
        }
    }
    processes.plant = Some(plant_end.clone());
    let plant_result: Option<PlantResult> = read_json(&out.join("plant.json"));
    let controller_result: Option<ControllerResult> = read_json(&out.join("controller.json"));
    let missing = plant_result.is_none();
    // A plant that died wrote nothing: the summary still says what is known.
    let p = plant_result.unwrap_or_else(|| PlantResult {
        cycles: last_plant_cycle,
        cycles_planned: planned,
        controller: kind.name().into(),
        stopped_early: Some(format!("the plant process ended ({}) without results", plant_end.status)),
        ..PlantResult::default()
    });
    let lockstep_abort = lockstep_abort.or_else(|| p.lockstep_abort.clone());
    let loop_times = (p.loop_started_ns, p.loop_ended_ns);
    let mut summary = summarise(schedule, &req.schedule, run_id, p, controller_result, processes);
    summary.recording.bytes = std::fs::metadata(out.join("run.mcap")).map(|m| m.len()).unwrap_or(0);
    if summary.cycles > 0 && loop_times.0 > 0 {
        let ms = |ns: u64| ns as f64 / 1e6;
        let done_ns = now_ns();
        summary.phases = Some(Phases {
            startup_ms: ms(loop_times.0.saturating_sub(called_ns + lead_ns)),
            lead_ms: ms(lead_ns),
            loop_s: (loop_times.1 - loop_times.0) as f64 * 1e-9,
            shutdown_ms: ms(done_ns.saturating_sub(loop_times.1)),
            wall_s: (done_ns - called_ns) as f64 * 1e-9,
        });
    }
    summary.floor = floor;
    summary.interrupted = crate::rt::stop_requested();
    if missing {
        summary.degraded = true;
        summary.degraded_reasons.push(format!("plant process ended: {}; recording readable up to its last chunk (skyloop mcap-recover)", plant_end.status));
    }
    if let Some(why) = &lockstep_abort {
        summary.degraded = true;
        summary.degraded_reasons.push(format!("lockstep stopped: {why}"));
    }
    crate::node::write_result(&out.join("summary.json"), &summary)?;
    if let Some(why) = lockstep_abort {
        return Err(RunError::LockstepAborted { why });
    }
    if missing {
        return Err(RunError::NoPlantResult { status: plant_end.status, path: out.join("plant.json") });
    }
    if !plant_end.success {
        return Err(RunError::PlantFailed { status: plant_end.status });
    }
    Ok((summary, out))
}

/// Gives up the output folder's space reserve when the run ends, however it ends.
struct Reserve(PathBuf);

impl Drop for Reserve {
    fn drop(&mut self) {
        crate::node::give_up_reserve(&self.0);
    }
}

/// Takes the output folder for this run: an exclusive `flock` on `DIR/.lock`,
/// held until the returned file is dropped (or the process dies), with this
/// process's pid inside for the run that finds it taken.
fn lock_out(out: &Path) -> Result<std::fs::File> {
    use std::io::{Read, Seek, Write};
    use std::os::fd::AsRawFd;
    let path = out.join(".lock");
    let mut f = std::fs::OpenOptions::new().read(true).write(true).create(true).truncate(false).open(&path).map_err(RunError::io(&path, "create"))?;
    // SAFETY: flock on a file descriptor this function owns.
    if unsafe { libc::flock(f.as_raw_fd(), libc::LOCK_EX | libc::LOCK_NB) } != 0 {
        let mut pid = String::new();
        let _ = f.read_to_string(&mut pid);
        return Err(RunError::OutInUse { path: out.to_path_buf(), pid: pid.trim().to_string() });
    }
    f.set_len(0).and_then(|_| f.rewind()).and_then(|_| write!(f, "{}", std::process::id())).map_err(RunError::io(&path, "write"))?;
    Ok(f)
}

fn summarise(schedule: &Schedule, source: &Path, run_id: String, p: PlantResult, c: Option<ControllerResult>, processes: Processes) -> RunSummary {
    let mut reasons = Vec::new();
    if let Some(end) = &processes.controller {
        if !end.success {
            reasons.push(format!("controller process ended: {}", end.status));
        }
    }
    if p.plant_failsafe_cycles > 0 {
        reasons.push(format!("plant fail-safe engaged for {} cycles", p.plant_failsafe_cycles));
    }
    if let Some(why) = &p.stopped_early {
        reasons.push(format!("stopped early: {why}"));
    }
    if let Some(e) = &p.record_error {
        reasons.push(format!("recording failed: {e}; at least {} records kept in complete chunks", p.records_kept));
    }
    if p.records_dropped > 0 {
        reasons.push(format!("{} records dropped from the recording", p.records_dropped));
    }
    if p.take_ups_unrecorded > 0 {
        reasons.push(format!("{} command take-ups missing from /plant/take_up", p.take_ups_unrecorded));
    }
    if p.unmatched_commands > 0 {
        reasons.push(format!("{} commands refused: they answer no frame the plant sent", p.unmatched_commands));
    }
    let run = &schedule.run;
    RunSummary {
        schedule: source.display().to_string(),
        mode: run.mode.name(),
        controller: p.controller.clone(),
        run_id,
        duration_s: p.cycles as f64 * PLANT_STEP_S,
        cycles: p.cycles,
        failsafe_cycles: p.controller_failsafe_cycles,
        plant_failsafe_cycles: p.plant_failsafe_cycles,
        floor: None,
        ride: p.ride,
        timing: Timing {
            wake_latency_us: p.wake_latency_us,
            controller_wake_latency_us: c.as_ref().map(|c| c.wake_latency_us).unwrap_or(p.controller_wake_latency_us),
            e2e_latency_us: p.e2e_latency_us,
            exec_us: ExecTimes { plant: p.exec_plant_us, controller: c.as_ref().map(|c| c.exec_us).unwrap_or(p.exec_controller_us) },
            command_age_cycles: p.command_age_cycles,
            cycles: p.cycles,
            overruns: p.overruns,
            deadline_misses: p.deadline_misses,
            controller_skipped_periods: c.as_ref().map(|c| c.skipped_periods).unwrap_or(0),
            unmatched_commands: p.unmatched_commands,
            sched_policy: p.sched_policy,
            controller_sched_policy: c.as_ref().map(|c| c.sched_policy),
            rt_allocations: [p.rt_allocations, c.as_ref().map(|c| c.rt_allocations).unwrap_or(0)],
            transport_allocations: [p.transport_allocations, c.as_ref().map(|c| c.transport_allocations).unwrap_or(0)],
        },
        phases: None,
        recording: Recording {
            file: (schedule.record.mode != crate::schedule::RecordMode::Off).then(|| "run.mcap".into()),
            mode: schedule.record.mode.name(),
            encoding: schedule.record.options.encoding.name(),
            topics: schedule.record.topics(),
            every_cycles: schedule.record.options.every_cycles,
            bytes: 0,
            records: p.records_written, records_kept: p.records_kept, error: p.record_error.clone(), dropped: p.records_dropped, take_ups_unrecorded: p.take_ups_unrecorded },
        degraded: !reasons.is_empty(),
        degraded_reasons: reasons,
        interrupted: false,
        non_finite: p.non_finite.clone(),
        events: p.events.clone(),
        processes,
        transport: run.transport,
        can: (run.transport == Transport::Can).then(|| CanSummary {
            iface: run.can_iface.clone(),
            bus_load: crate::node::bus::load_of(schedule).unwrap_or(f64::NAN),
            link_errors: [p.can, c.as_ref().and_then(|c| c.can)].iter().flatten().map(|k| k.errors()).sum(),
            plant: p.can,
            controller: c.as_ref().and_then(|c| c.can),
        }),
    }
}

fn read_json<T: serde::de::DeserializeOwned>(path: &Path) -> Option<T> {
    std::fs::read_to_string(path).ok().and_then(|t| serde_json::from_str(&t).ok())
}


/// A name for one run's shared-memory services, unique among the runs of this
/// process and of every other: `skyloop test --jobs N` starts runs from
/// several threads at once, and a coarse VM clock gives them the same
/// nanosecond, so a per-process counter makes the difference.
fn new_run_id() -> String {
    static RUNS: AtomicU64 = AtomicU64::new(0);
    let n = RUNS.fetch_add(1, Ordering::Relaxed);
    format!("{}-{}-{}", std::process::id(), n, now_ns() % 1_000_000_000_000)
}

#[cfg(test)]
mod run_id_tests {
    #[test]
    fn run_ids_started_together_differ() {
        let ids: Vec<String> = (0..64).map(|_| super::new_run_id()).collect();
        let unique: std::collections::HashSet<&String> = ids.iter().collect();
        assert_eq!(unique.len(), ids.len());
    }
}
