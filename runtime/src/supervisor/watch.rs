//! Watching a started run: the supervisor says it is alive, follows the
//! plant's heartbeats (showing the cycle on a terminal), notes a controller
//! that ends, and in lockstep stops the run when a node ends or falls silent,
//! since lockstep never goes on without one.

use std::process::Child;
use std::time::Duration;

use skyloop_io::messages::{ControlMsg, HeartbeatMsg};
use skyloop_io::shm::{send, SupervisorPorts};

use super::nodes::{ended, wait_end};
use super::summary::Processes;
use crate::rt::now_ns;
use skyloop_schedule::{Mode, Schedule};

/// What watching a run found.
pub(super) struct Watched {
    /// How the processes ended (the plant's always set).
    pub processes: Processes,
    /// The plant's last heartbeat cycle: what is known of a plant that died.
    pub last_plant_cycle: u64,
    /// Why a lockstep run was stopped, if it was.
    pub lockstep_abort: Option<String>,
}

fn stop(ports: &SupervisorPorts) {
    let _ = send(
        &ports.control,
        ControlMsg {
            command: ControlMsg::STOP,
            reserved: 0,
            start_ns: 0,
        },
    );
}

/// Watches the run started at `start_ns` until the plant ends, then stops the
/// controller and waits for it.
pub(super) fn watch(
    ports: &SupervisorPorts,
    plant: &mut Child,
    controller: &mut Option<Child>,
    schedule: &Schedule,
    start_ns: u64,
    live: bool,
    announce: bool,
) -> Watched {
    let planned = schedule.cycles();
    let mut processes = Processes::default();
    let mut stop_sent = false;
    let mut last_plant_cycle = 0;
    let lockstep = schedule.run.mode == Mode::Lockstep;
    let mut lockstep_abort: Option<String> = None;
    let silence_ns = schedule.run.lockstep_silence_ns();
    let mut plant_heard_ns = now_ns();
    let plant_end = loop {
        if crate::rt::stop_requested() && !stop_sent {
            stop_sent = true;
            stop(ports);
        }
        if !stop_sent {
            // The nodes take a silent supervisor for dead.
            // With the time base, for a node that looks after START was overtaken.
            let _ = send(
                &ports.control,
                ControlMsg {
                    command: ControlMsg::ALIVE,
                    reserved: 0,
                    start_ns,
                },
            );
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
                // Under a suite the case's degraded reasons say it, beside its case.
                if !e.success && announce {
                    eprintln!(
                        "\nrun: the controller process (pid {}) ended: {}",
                        e.pid, e.status
                    );
                }
                // One the supervisor stopped (a signal) ended as asked.
                if lockstep && lockstep_abort.is_none() && !stop_sent {
                    lockstep_abort = Some(format!(
                        "the controller process (pid {}) ended during the run: {}",
                        e.pid, e.status
                    ));
                    stop_sent = true;
                    stop(ports);
                }
                processes.controller = Some(e);
            }
        }
        if let Some(e) = ended(plant) {
            break e;
        }
        if lockstep
            && lockstep_abort.is_none()
            && now_ns().saturating_sub(plant_heard_ns) > silence_ns
        {
            // The plant says it is alive even while it waits: silence means it is stopped or stuck.
            lockstep_abort = Some(format!(
                "the plant process (pid {}) was silent for {:.1} s (run.lockstep_silence_s)",
                plant.id(),
                silence_ns as f64 * 1e-9
            ));
            stop(ports);
            break wait_end(plant, Duration::from_secs(5));
        }
        std::thread::sleep(Duration::from_millis(if lockstep { 2 } else { 20 }));
    };
    if live {
        eprintln!();
    }
    stop(ports);
    if processes.controller.is_none() {
        if let Some(c) = controller.as_mut() {
            processes.controller = Some(wait_end(c, Duration::from_secs(5)));
        }
    }
    processes.plant = Some(plant_end);
    Watched {
        processes,
        last_plant_cycle,
        lockstep_abort,
    }
}
