//! `summary.json`: what a run's nodes, processes and folder say, gathered
//! into one record. [`summarise`] makes it whole from what was collected;
//! nothing in it is patched afterwards.
//!
//! A figure nobody measured is null, never 0: a histogram without a sample,
//! and every count the plant keeps when the plant left no result (it was
//! killed, or its `plant.json` was refused), whatever ended the run.

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::closed_loop::controller_loop::ControllerResult;
use crate::closed_loop::plant_loop::PlantResult;
use crate::closed_loop::Event;
use crate::ride::Ride;
use crate::timing::Stats;
use skyloop_schedule::limits::PLANT_STEP_S;
use skyloop_schedule::{Schedule, Transport};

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
    /// Plant cycles run (without the plant's result, the last the supervisor saw).
    pub cycles: u64,
    /// Cycles the controller's fail-safe held the passive current.
    pub failsafe_cycles: Option<u64>,
    /// Cycles the plant's own fail-safe held it (controller silent, link bad).
    pub plant_failsafe_cycles: Option<u64>,
    /// The machine's own wake-up latency, measured just before a realtime run.
    pub floor: Option<Floor>,
    /// Ride figures; null when the plant left no result to take them from
    /// (unknown, never 0).
    pub ride: Option<Ride>,
    /// Timing.
    pub timing: Timing,
    /// The recording.
    pub recording: RecordingSummary,
    /// Start-up, loop and shutdown times (null when the loop never ran).
    pub phases: Option<Phases>,
    /// Whether the run degraded (a process died, the fail-safe engaged, it stopped early).
    pub degraded: bool,
    /// Why.
    pub degraded_reasons: Vec<String>,
    /// What the nodes noted at set-up, each after its node's name: real-time
    /// set-up they could not do, a library loaded for an FMU's code.
    pub notes: Vec<String>,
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
    /// What the XCP slave did, where there was one.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub xcp: Option<crate::calibrate::XcpSummary>,
    /// Every calibration the controller applied through XCP: its task cycle,
    /// the first frame processed with it, the parameter, old and new value.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub calibrations: Vec<crate::calibrate::ControllerChange>,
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
    /// What each message of an ECU's own bus did (`[can] dbc`), by name.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub messages: Option<std::collections::BTreeMap<String, skyloop_io::can::bench::MessageCounts>>,
    /// Each residual signal XCP changed, with the plant cycle whose frames first carried it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub residual_changes: Option<crate::calibrate::residual::ResidualChanges>,
    /// Frames the plant sent and received that `run.mcap` holds on `/can/frames`.
    pub frames_recorded: u64,
    /// Frames the plant sent and received that the recording could not take
    /// (its queue full): `/can/frames` misses them.
    pub frames_dropped: u64,
}

/// The `timing` block.
#[derive(Debug, Serialize)]
pub struct Timing {
    /// Plant wake-up latency.
    #[serde(serialize_with = "measured")]
    pub wake_latency_us: Stats,
    /// Controller wake-up latency.
    #[serde(serialize_with = "measured")]
    pub controller_wake_latency_us: Stats,
    /// Sensor frame published to command taken up by the plant.
    #[serde(serialize_with = "measured")]
    pub e2e_latency_us: Stats,
    /// A plant cycle's planned start to its frame's publication.
    #[serde(serialize_with = "measured")]
    pub frame_latency_us: Stats,
    /// Each cycle's time where no wake-up and no execution is measured: its
    /// frame's publication, and its command's delivery beyond the plant's
    /// own absence from the link ([`crate::misses`]).
    #[serde(serialize_with = "measured")]
    pub unexplained_us: Stats,
    /// The plant's period (us).
    pub plant_period_us: f64,
    /// The controller's period (us).
    pub controller_period_us: f64,
    /// The controller's phase after the plant's period start (us).
    pub controller_phase_us: f64,
    /// Execution time per task.
    pub exec_us: ExecTimes,
    /// Age of the applied command (cycles).
    #[serde(serialize_with = "measured")]
    pub command_age_cycles: Stats,
    /// Plant cycles.
    pub cycles: u64,
    /// Cycles that ran past their period.
    pub overruns: Option<u64>,
    /// Commands that missed their deadline.
    pub deadline_misses: Option<u64>,
    /// Those misses by cause ([`crate::misses`]); null when the run's timing
    /// could not be read.
    pub misses_by_cause: Option<crate::misses::MissCauses>,
    /// Controller wake-ups skipped because its previous cycle ran past them.
    pub controller_skipped_periods: u64,
    /// Commands refused because they answer no frame the plant sent.
    pub unmatched_commands: Option<u64>,
    /// The plant's scheduling policy.
    pub sched_policy: crate::rt::SchedPolicy,
    /// The controller's scheduling policy (none without a controller process).
    pub controller_sched_policy: Option<crate::rt::SchedPolicy>,
    /// skyloop's own allocations in the real-time loops after start (null
    /// when the plant left no result).
    pub rt_allocations: Option<PerNode>,
    /// Allocations inside iceoryx2 in those loops.
    pub transport_allocations: Option<PerNode>,
}

/// A count of each node.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct PerNode {
    /// The plant node's.
    pub plant: u64,
    /// The controller node's (0 without a controller process).
    pub controller: u64,
}

/// Execution times per task.
#[derive(Debug, Serialize)]
pub struct ExecTimes {
    /// The plant task.
    #[serde(serialize_with = "measured")]
    pub plant: Stats,
    /// The controller task.
    #[serde(serialize_with = "measured")]
    pub controller: Stats,
}

/// The `recording` block.
#[derive(Debug, Serialize)]
pub struct RecordingSummary {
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
    /// Records written (null when the plant left no result, as for every
    /// count of the plant's below).
    pub records: Option<u64>,
    /// Of those, the records in chunks known complete: at least what the file gives back after a
    /// failed or killed recording (`skyloop mcap-recover` makes such a file whole).
    pub records_kept: Option<u64>,
    /// Why the recording failed, naming the file.
    pub error: Option<String>,
    /// Records dropped for a full queue.
    pub dropped: Option<u64>,
    /// Command take-ups beyond what one cycle's record holds, not on `/plant/take_up`.
    pub take_ups_unrecorded: Option<u64>,
    /// Where the live view listened, and the records it sent to viewers.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub live: Option<LiveSummary>,
}

/// A histogram's figures, or null when it has no sample (nothing was
/// measured: 0 would claim a latency of 0).
fn measured<S: serde::Serializer>(s: &Stats, ser: S) -> Result<S::Ok, S::Error> {
    if s.count == 0 {
        ser.serialize_none()
    } else {
        ser.serialize_some(s)
    }
}

/// The live view of a run.
#[derive(Debug, Serialize, Deserialize, Clone, PartialEq)]
pub struct LiveSummary {
    /// `host:port`.
    pub listen: String,
    /// Messages per topic per second to viewers.
    pub rate_hz: f64,
    /// Records sent (each topic's message of one cycle).
    pub sent: u64,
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

/// Everything a run leaves to summarise.
pub(super) struct Collected<'a> {
    pub schedule: &'a Schedule,
    /// The schedule file as given.
    pub source: &'a Path,
    pub run_id: String,
    pub plant: PlantResult,
    pub controller: Option<ControllerResult>,
    pub processes: Processes,
    pub floor: Option<Floor>,
    /// `run.mcap`'s size (B).
    pub recording_bytes: u64,
    pub phases: Option<Phases>,
    /// A signal stopped the run.
    pub interrupted: bool,
    /// Degradations the supervisor saw itself (a plant without results, a lockstep abort).
    pub degraded_reasons: Vec<String>,
    /// The misses' causes, or why they could not be read.
    pub misses: Result<crate::misses::Attribution, String>,
    /// The plant's result was read (its figures are known).
    pub plant_reported: bool,
}

/// The summary of what was collected.
pub(super) fn summarise(k: Collected<'_>) -> RunSummary {
    let Collected {
        schedule,
        source,
        run_id,
        plant: p,
        controller: c,
        processes,
        floor,
        recording_bytes,
        phases,
        interrupted,
        degraded_reasons,
        misses,
        plant_reported,
    } = k;
    let mut reasons = Vec::new();
    if let Some(end) = &processes.controller {
        if !end.success {
            reasons.push(format!("controller process ended: {}", end.status));
        }
    }
    if p.plant_failsafe_cycles > 0 {
        reasons.push(format!(
            "plant fail-safe engaged for {} cycles",
            p.plant_failsafe_cycles
        ));
    }
    if let Some(why) = &p.stopped_early {
        reasons.push(format!("stopped early: {why}"));
    }
    if let Some(e) = &p.record_error {
        reasons.push(format!(
            "recording failed: {e}; at least {} records kept in complete chunks",
            p.records_kept
        ));
    }
    if p.records_dropped > 0 {
        reasons.push(format!(
            "{} records dropped from the recording",
            p.records_dropped
        ));
    }
    if p.can_frames_dropped > 0 {
        reasons.push(format!(
            "{} CAN frames dropped from /can/frames",
            p.can_frames_dropped
        ));
    }
    if p.take_ups_unrecorded > 0 {
        reasons.push(format!(
            "{} command take-ups missing from /plant/take_up",
            p.take_ups_unrecorded
        ));
    }
    if p.unmatched_commands > 0 {
        reasons.push(format!(
            "{} commands refused: they answer no frame the plant sent",
            p.unmatched_commands
        ));
    }
    reasons.extend(degraded_reasons);
    if let Err(e) = &misses {
        reasons.push(format!("deadline misses not attributed: {e}"));
    }
    let misses = misses.ok();
    let run = &schedule.run;
    // The plant's own counts, known only from its result.
    let known = |v: u64| plant_reported.then_some(v);
    RunSummary {
        schedule: source.display().to_string(),
        mode: run.mode.name(),
        controller: p.controller.clone(),
        run_id,
        duration_s: p.cycles as f64 * PLANT_STEP_S,
        cycles: p.cycles,
        failsafe_cycles: known(p.controller_failsafe_cycles),
        plant_failsafe_cycles: known(p.plant_failsafe_cycles),
        floor,
        ride: (plant_reported && p.cycles > 0).then_some(p.ride),
        timing: Timing {
            wake_latency_us: p.wake_latency_us,
            controller_wake_latency_us: c
                .as_ref()
                .map(|c| c.wake_latency_us)
                .unwrap_or(p.controller_wake_latency_us),
            e2e_latency_us: p.e2e_latency_us,
            frame_latency_us: p.frame_latency_us,
            unexplained_us: misses
                .as_ref()
                .map(|m| m.unexplained_us)
                .unwrap_or_default(),
            plant_period_us: schedule.realtime.plant.period_ns as f64 * 1e-3,
            controller_period_us: schedule.realtime.controller.period_ns as f64 * 1e-3,
            controller_phase_us: schedule.realtime.controller.phase_ns as f64 * 1e-3,
            exec_us: ExecTimes {
                plant: p.exec_plant_us,
                controller: c
                    .as_ref()
                    .map(|c| c.exec_us)
                    .unwrap_or(p.exec_controller_us),
            },
            command_age_cycles: p.command_age_cycles,
            cycles: p.cycles,
            overruns: known(p.overruns),
            deadline_misses: known(p.deadline_misses),
            misses_by_cause: misses.as_ref().map(|m| m.causes),
            controller_skipped_periods: c.as_ref().map(|c| c.skipped_periods).unwrap_or(0),
            unmatched_commands: known(p.unmatched_commands),
            sched_policy: p.sched_policy,
            controller_sched_policy: c.as_ref().map(|c| c.sched_policy),
            rt_allocations: plant_reported.then(|| PerNode {
                plant: p.rt_allocations,
                controller: c.as_ref().map(|c| c.rt_allocations).unwrap_or(0),
            }),
            transport_allocations: plant_reported.then(|| PerNode {
                plant: p.transport_allocations,
                controller: c.as_ref().map(|c| c.transport_allocations).unwrap_or(0),
            }),
        },
        phases,
        recording: RecordingSummary {
            file: (schedule.record.mode != skyloop_schedule::RecordMode::Off)
                .then(|| "run.mcap".into()),
            mode: schedule.record.mode.name(),
            encoding: schedule.record.options.encoding.name(),
            topics: schedule.record.topics(),
            every_cycles: schedule.record.options.every_cycles,
            bytes: recording_bytes,
            records: known(p.records_written),
            records_kept: known(p.records_kept),
            error: p.record_error.clone(),
            dropped: known(p.records_dropped),
            take_ups_unrecorded: known(p.take_ups_unrecorded),
            live: schedule.live.as_ref().map(|l| LiveSummary {
                listen: l.listen.clone(),
                rate_hz: l.rate_hz,
                sent: p.live_sent,
            }),
        },
        degraded: !reasons.is_empty(),
        degraded_reasons: reasons,
        notes: p
            .notes
            .iter()
            .map(|n| format!("plant: {n}"))
            .chain(
                c.iter()
                    .flat_map(|c| c.notes.iter().map(|n| format!("controller: {n}"))),
            )
            .collect(),
        interrupted,
        non_finite: p.non_finite.clone(),
        events: {
            let mut e = p.events.clone();
            for a in c.iter().flat_map(|c| &c.calibrations) {
                let what = format!(
                    "calibration {}: {} from {} to {} (controller task cycle {})",
                    a.seq, a.parameter, a.old, a.new, a.task_cycle
                );
                e.push(crate::closed_loop::Event {
                    cycle: a.frame_cycle,
                    time_s: a.frame_cycle as f64 * PLANT_STEP_S,
                    what,
                });
            }
            e.sort_by_key(|e| e.cycle);
            e
        },
        xcp: p.xcp.clone(),
        calibrations: c
            .as_ref()
            .map(|c| c.calibrations.clone())
            .unwrap_or_default(),
        processes,
        transport: run.transport,
        can: (run.transport == Transport::Can).then(|| CanSummary {
            iface: run.can_iface.clone(),
            bus_load: crate::can_wire::load_of(schedule).unwrap_or(f64::NAN),
            link_errors: [p.can, c.as_ref().and_then(|c| c.can)]
                .iter()
                .flatten()
                .map(|k| k.errors())
                .sum(),
            plant: p.can,
            controller: c.as_ref().and_then(|c| c.can),
            messages: p.can_messages.clone(),
            residual_changes: p.residual_changes.clone(),
            frames_recorded: p.can_frames_recorded,
            frames_dropped: p.can_frames_dropped,
        }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn schedule() -> Schedule {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../schedules/snaking_50kmh.toml");
        Schedule::resolve(&path, &[], None).unwrap().schedule
    }

    fn collected(schedule: &Schedule, plant: PlantResult, reported: bool) -> Collected<'_> {
        Collected {
            schedule,
            source: Path::new("s.toml"),
            run_id: "t".into(),
            plant,
            controller: None,
            processes: Processes::default(),
            floor: None,
            recording_bytes: 0,
            phases: None,
            interrupted: false,
            degraded_reasons: vec![],
            misses: Err("no misses.json".into()),
            plant_reported: reported,
        }
    }

    #[test]
    fn without_the_plants_result_its_figures_are_null_not_zero() {
        let s = schedule();
        // What the supervisor makes of a plant that died: the cycles it saw, nothing else.
        let dead = PlantResult {
            cycles: 1200,
            ..PlantResult::default()
        };
        let v = serde_json::to_value(summarise(collected(&s, dead, false))).unwrap();
        assert_eq!(v["cycles"], 1200);
        for path in [
            "/ride",
            "/failsafe_cycles",
            "/plant_failsafe_cycles",
            "/timing/wake_latency_us",
            "/timing/controller_wake_latency_us",
            "/timing/e2e_latency_us",
            "/timing/frame_latency_us",
            "/timing/unexplained_us",
            "/timing/exec_us/plant",
            "/timing/exec_us/controller",
            "/timing/command_age_cycles",
            "/timing/overruns",
            "/timing/deadline_misses",
            "/timing/misses_by_cause",
            "/timing/unmatched_commands",
            "/timing/rt_allocations",
            "/timing/transport_allocations",
            "/recording/records",
            "/recording/records_kept",
            "/recording/dropped",
            "/recording/take_ups_unrecorded",
        ] {
            assert!(
                v.pointer(path).unwrap().is_null(),
                "{path}: {}",
                v.pointer(path).unwrap()
            );
        }
        // Schedule figures are known whatever happened.
        assert_eq!(v["timing"]["plant_period_us"], 1000.0);
    }

    #[test]
    fn a_result_gives_its_measured_figures_and_nulls_only_the_unmeasured() {
        let s = schedule();
        let mut wake = crate::timing::Hist::new();
        wake.record_ns(12_000);
        let ran = PlantResult {
            cycles: 3,
            wake_latency_us: wake.stats_us(),
            ..PlantResult::default()
        };
        let v = serde_json::to_value(summarise(collected(&s, ran, true))).unwrap();
        assert_eq!(v["timing"]["wake_latency_us"]["count"], 1);
        assert_eq!(v["timing"]["overruns"], 0);
        assert_eq!(v["recording"]["dropped"], 0);
        assert!(v["ride"].is_object());
        // Nothing measured the end-to-end latency: unknown, not 0 us.
        assert!(v["timing"]["e2e_latency_us"].is_null());
    }
}
