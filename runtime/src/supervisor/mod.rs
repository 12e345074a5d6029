//! The supervisor of a run: resolves the schedule once and writes it into the
//! run folder, spawns the plant and the controller as processes of their own
//! (`skyloop plant-node`, `skyloop controller-node`) on that file, waits until
//! both report ready over iceoryx2, starts them on a common time base, watches
//! them, and collects their results into `summary.json`. A controller that dies
//! is reported with its exit status while the plant goes on under its
//! fail-safe; the summary then says the run degraded.

mod nodes;
mod summary;
mod watch;

use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

use skyloop_io::messages::ControlMsg;
use skyloop_io::shm::{send, Link};

pub use summary::{
    CanSummary, ExecTimes, Floor, Phases, ProcessEnd, Processes, RecordingSummary, RunSummary,
    Timing,
};

use crate::closed_loop::controller_loop::ControllerResult;
use crate::closed_loop::plant_loop::PlantResult;
use crate::error::{Result, RunError};
use crate::rt::now_ns;
use skyloop_schedule::{Mode, Override, RunOptions, Schedule};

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
    /// The run folder (default `out/run/<schedule name>`).
    pub out: Option<PathBuf>,
    /// Show the live cycle count on a terminal (off when runs go in parallel).
    pub live: bool,
    /// The run id of a session that holds the run (`skyloop.Session(mode =
    /// "lockstep")`): the run's services take this id, so that the session
    /// opens them, and the plant node steps only as the session grants
    /// (`crate::node::held`). `None`: a run of its own.
    pub held: Option<String>,
}

/// The most a result file (`verdicts.json`, `summary.json`, a manifest, a
/// baseline) may hold: a few kB each, a manifest some MB at 20 000 cases.
pub const MAX_RESULT_BYTES: u64 = 64 << 20;

/// The lead of a real-time start: every node must have the time base before it.
pub const REALTIME_LEAD_NS: u64 = 100_000_000;

/// The lead of a lockstep start.
pub const LOCKSTEP_LEAD_NS: u64 = 2_000_000;

/// Makes every later run spawn its nodes from `exe` (a `skyloop` binary)
/// instead of this process's own executable: for a process that is not
/// `skyloop` itself, such as the Python package's interpreter.
pub fn use_node_exe(exe: PathBuf) {
    nodes::set_node_exe(exe);
}

/// Runs a schedule: returns its summary and the run folder, where
/// `summary.json` has been written.
pub fn run(req: &RunRequest) -> Result<(RunSummary, PathBuf)> {
    let called_ns = now_ns();
    let resolved = Schedule::resolve(&req.schedule, &req.overrides, req.run.clone())?;
    let schedule = &resolved.schedule;
    let out = req
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from("out/run").join(&schedule.name));
    std::fs::create_dir_all(&out).map_err(RunError::io(&out, "create"))?;
    let _lock = lock_out(&out)?;
    for stale in ["plant.json", "controller.json", "summary.json", "run.mcap"] {
        let _ = std::fs::remove_file(out.join(stale));
    }
    crate::node::take_reserve(&out)?;
    let _reserve = Reserve(out.clone());
    let resolved_path = resolved.write(&out)?;
    let floor = measure_floor(schedule);
    if req.held.is_some() && schedule.run.mode != Mode::Lockstep {
        return Err(RunError::Unsupported {
            path: schedule.path.clone(),
            why: "a session holds only a lockstep run (run.mode = \"lockstep\")",
        });
    }
    let run_id = req.held.clone().unwrap_or_else(new_run_id);
    let held = req.held.is_some();
    let link = Link::open(&run_id, "skyloop-supervisor")?;
    if link.cleaned_dead_nodes > 0 {
        eprintln!(
            "run: removed the resources of {} dead node(s) of earlier runs",
            link.cleaned_dead_nodes
        );
    }
    let ports = link.supervisor_ports()?;
    // Ctrl-C stops the nodes through run control, and the summary is still written.
    crate::rt::handle_stop_signals();
    let mut plant = nodes::spawn("plant-node", &resolved_path, &run_id, &out, held)?;
    let mut controller = if schedule.controller.runs_in_skyloop() {
        Some(nodes::spawn(
            "controller-node",
            &resolved_path,
            &run_id,
            &out,
            held,
        )?)
    } else {
        None
    };
    crate::node::write_result(
        &out.join("pids.json"),
        &serde_json::json!({"plant": plant.id(), "controller": controller.as_ref().map(|c| c.id())}),
    )?;
    nodes::wait_ready(&ports, &mut plant, &mut controller)?;
    // Real-time loops start together on a common time base, far enough ahead
    // for every node to have seen it; lockstep loops pace each other and need
    // only the message's way there.
    let lead_ns = if schedule.run.mode == Mode::Realtime {
        REALTIME_LEAD_NS
    } else {
        LOCKSTEP_LEAD_NS
    };
    let start_ns = now_ns() + lead_ns;
    let _ = send(
        &ports.control,
        ControlMsg {
            command: ControlMsg::START,
            reserved: 0,
            start_ns,
        },
    );
    let live = req.live && std::io::stderr().is_terminal();
    let watched = watch::watch(
        &ports,
        &mut plant,
        &mut controller,
        schedule,
        start_ns,
        live,
        req.live,
    );

    let mut degraded_reasons = Vec::new();
    let plant_result = read_result::<PlantResult>(&out.join("plant.json")).unwrap_or_else(|why| {
        degraded_reasons.push(why);
        None
    });
    let controller_result = read_result::<ControllerResult>(&out.join("controller.json"))
        .unwrap_or_else(|why| {
            degraded_reasons.push(why);
            None
        });
    let missing = plant_result.is_none();
    let plant_end = watched.processes.plant.clone().unwrap_or(ProcessEnd {
        pid: plant.id(),
        status: "unknown".into(),
        success: false,
    });
    // A plant that died wrote nothing: the summary still says what is known.
    let p = plant_result.unwrap_or_else(|| PlantResult {
        cycles: watched.last_plant_cycle,
        cycles_planned: schedule.cycles(),
        controller: schedule.controller.name().into(),
        stopped_early: Some(format!(
            "the plant process ended ({}) without results",
            plant_end.status
        )),
        ..PlantResult::default()
    });
    if missing {
        degraded_reasons.push(format!("plant process ended: {}; recording readable up to its last chunk (skyloop mcap-recover)", plant_end.status));
    }
    let model_error = match (
        &p.model_error,
        controller_result
            .as_ref()
            .and_then(|c| c.model_error.clone()),
    ) {
        (Some(why), _) => Some(("plant", why.clone())),
        (None, Some(why)) => Some(("controller", why)),
        (None, None) => None,
    };
    if let Some((role, why)) = &model_error {
        degraded_reasons.push(format!("the {role}'s model failed at {why}"));
    }
    let lockstep_abort = watched.lockstep_abort.or_else(|| p.lockstep_abort.clone());
    if let Some(why) = &lockstep_abort {
        degraded_reasons.push(format!("lockstep stopped: {why}"));
    }
    // Every miss given its cause, from what the nodes timed; listed beside the summary.
    let misses = crate::misses::of_dir(&out, schedule);
    if let Ok(m) = &misses {
        if let Err(e) = crate::misses::write(&out.join(crate::misses::MISSES_FILE), m) {
            degraded_reasons.push(e.to_string());
        }
    }
    let done_ns = now_ns();
    let ms = |ns: u64| ns as f64 / 1e6;
    let phases = (p.cycles > 0 && p.loop_started_ns > 0).then(|| Phases {
        startup_ms: ms(p.loop_started_ns.saturating_sub(called_ns + lead_ns)),
        lead_ms: ms(lead_ns),
        loop_s: p.loop_ended_ns.saturating_sub(p.loop_started_ns) as f64 * 1e-9,
        shutdown_ms: ms(done_ns.saturating_sub(p.loop_ended_ns)),
        wall_s: done_ns.saturating_sub(called_ns) as f64 * 1e-9,
    });
    let summary = summary::summarise(summary::Collected {
        schedule,
        source: &req.schedule,
        run_id,
        plant: p,
        controller: controller_result,
        processes: watched.processes,
        floor,
        recording_bytes: std::fs::metadata(out.join("run.mcap"))
            .map(|m| m.len())
            .unwrap_or(0),
        phases,
        interrupted: crate::rt::stop_requested(),
        degraded_reasons,
        misses,
        plant_reported: !missing,
    });
    crate::node::write_result(&out.join("summary.json"), &summary)?;
    if let Some((role, why)) = model_error {
        return Err(RunError::ModelFailed { role, why });
    }
    if let Some(why) = lockstep_abort {
        return Err(RunError::LockstepAborted { why });
    }
    if missing {
        return Err(RunError::NoPlantResult {
            status: plant_end.status,
            path: out.join("plant.json"),
        });
    }
    if !plant_end.success {
        return Err(RunError::PlantFailed {
            status: plant_end.status,
        });
    }
    Ok((summary, out))
}

/// The machine's own wake-up floor at the plant's period, priority and CPU,
/// the same minute as a realtime run (`[realtime] floor_s`).
fn measure_floor(schedule: &Schedule) -> Option<Floor> {
    let rt = &schedule.realtime;
    (schedule.run.mode == Mode::Realtime && rt.floor_s > 0.0).then(|| Floor {
        duration_s: rt.floor_s,
        wake_latency_us: crate::rt::wake_floor(
            rt.plant.period_ns,
            rt.plant.priority,
            rt.plant.cpu,
            rt.floor_s,
        )
        .stats_us(),
    })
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
    let mut f = std::fs::OpenOptions::new()
        .read(true)
        .write(true)
        .create(true)
        .truncate(false)
        .open(&path)
        .map_err(RunError::io(&path, "create"))?;
    // SAFETY: flock on a file descriptor this function owns.
    if unsafe { libc::flock(f.as_raw_fd(), libc::LOCK_EX | libc::LOCK_NB) } != 0 {
        let mut pid = String::new();
        let _ = f.read_to_string(&mut pid);
        return Err(RunError::OutInUse {
            path: out.to_path_buf(),
            pid: pid.trim().to_string(),
        });
    }
    f.set_len(0)
        .and_then(|_| f.rewind())
        .and_then(|_| write!(f, "{}", std::process::id()))
        .map_err(RunError::io(&path, "write"))?;
    Ok(f)
}

/// A node's result file: `None` when it wrote none (it died), the reason
/// when it wrote one that does not read back.
fn read_result<T: serde::de::DeserializeOwned>(
    path: &Path,
) -> std::result::Result<Option<T>, String> {
    if !path.exists() {
        return Ok(None);
    }
    let text = skyloop_core::params::read_bounded(path, MAX_RESULT_BYTES, "a node's result")
        .map_err(|e| format!("{}: {e}", path.display()))?;
    serde_json::from_str(&text)
        .map(Some)
        .map_err(|e| format!("{}: not a node's result: {e}", path.display()))
}

/// A name for one run's shared-memory services, unique among the runs of this
/// process and of every other: `skyloop test --jobs N` starts runs from
/// several threads at once, and a coarse VM clock gives them the same
/// nanosecond, so a per-process counter makes the difference.
pub fn new_run_id() -> String {
    static RUNS: AtomicU64 = AtomicU64::new(0);
    let n = RUNS.fetch_add(1, Ordering::Relaxed);
    format!(
        "{}-{}-{}",
        std::process::id(),
        n,
        now_ns() % 1_000_000_000_000
    )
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
