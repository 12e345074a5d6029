//! A node's watch on its supervisor: STOP through run control, and the
//! supervisor's death, seen as its ALIVE messages stopping (the second of two
//! ways; the kernel's parent-death signal is the first, see `rt::die_with_parent`).

use std::cell::Cell;

use skyloop_io::messages::{ControlMsg, HeartbeatMsg};
use skyloop_io::shm::{latest, Pub, Sub};

use crate::alloc_count::in_transport;
use crate::closed_loop::control::RunControl;
use crate::closed_loop::pacing::StopReason;
use crate::rt::now_ns;

/// How long a supervisor may be silent before its nodes take it for dead (ns);
/// it says ALIVE every 20 ms, and a busy machine may hold it back a while.
pub const SUPERVISOR_SILENCE_NS: u64 = 500_000_000;

/// The watch.
pub struct SupervisorWatch<'a> {
    control: &'a Sub<ControlMsg>,
    last_alive_ns: Cell<u64>,
    standalone: bool,
}

impl<'a> SupervisorWatch<'a> {
    /// A watch from now on; a standalone node has no supervisor to watch.
    pub fn new(control: &'a Sub<ControlMsg>, standalone: bool) -> Self {
        SupervisorWatch {
            control,
            last_alive_ns: Cell::new(now_ns()),
            standalone,
        }
    }

    /// Starts the silence count again (at the loop's start).
    pub fn reset(&self) {
        self.last_alive_ns.set(now_ns());
    }

    /// Why the node must stop, if it must.
    #[inline]
    pub fn check(&self) -> Option<StopReason> {
        let now = now_ns();
        match in_transport(|| latest(self.control)).map(|c| c.command) {
            Some(ControlMsg::STOP) => return Some(StopReason::Supervisor),
            Some(_) => self.last_alive_ns.set(now),
            None => {}
        }
        (!self.standalone && now.saturating_sub(self.last_alive_ns.get()) > SUPERVISOR_SILENCE_NS)
            .then_some(StopReason::SupervisorDied)
    }
}

/// A node's run control: its watch on the supervisor, and its heartbeat.
pub struct NodeControl<'a> {
    watch: SupervisorWatch<'a>,
    beat: &'a Pub<HeartbeatMsg>,
    node: u32,
}

impl<'a> NodeControl<'a> {
    /// Node `node` (`HeartbeatMsg::PLANT` or `CONTROLLER`) hearing `control`
    /// and beating on `beat`; a standalone node has no supervisor to lose.
    pub fn new(
        control: &'a Sub<ControlMsg>,
        beat: &'a Pub<HeartbeatMsg>,
        node: u32,
        standalone: bool,
    ) -> Self {
        NodeControl {
            watch: SupervisorWatch::new(control, standalone),
            beat,
            node,
        }
    }
}

impl RunControl for NodeControl<'_> {
    #[inline]
    fn heartbeat(&self, state: u32, cycle: u64, p99_wake_us: f64, misses: u64) {
        super::heartbeat(self.beat, self.node, state, cycle, p99_wake_us, misses);
    }

    #[inline]
    fn check(&self) -> Option<StopReason> {
        self.watch.check()
    }

    fn reset(&self) {
        self.watch.reset();
    }
}
