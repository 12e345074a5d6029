//! A node's watch on its supervisor: STOP through run control, and the
//! supervisor's death, seen as its ALIVE messages stopping (the second of two
//! ways; the kernel's parent-death signal is the first, see `rt::die_with_parent`).

use std::cell::Cell;

use skyloop_io::messages::ControlMsg;
use skyloop_io::shm::{latest, Sub};

use super::pacing::StopReason;
use crate::alloc_count::in_transport;
use crate::rt::now_ns;

/// How long a supervisor may be silent before its nodes take it for dead (ns);
/// it says ALIVE every 20 ms, and a busy machine may hold it back a while.
pub const SUPERVISOR_SILENCE_NS: u64 = 500_000_000;

/// The watch.
pub struct SupervisorWatch<'a> {
    /// None in one process (`skyloop simulate`): no supervisor.
    control: Option<&'a Sub<ControlMsg>>,
    last_alive_ns: Cell<u64>,
    standalone: bool,
}

impl<'a> SupervisorWatch<'a> {
    /// A watch from now on; a standalone node has no supervisor to watch.
    pub fn new(control: &'a Sub<ControlMsg>, standalone: bool) -> Self {
        SupervisorWatch { control: Some(control), last_alive_ns: Cell::new(now_ns()), standalone }
    }

    /// No supervisor at all: the loop runs in the process that called it.
    pub fn none() -> Self {
        SupervisorWatch { control: None, last_alive_ns: Cell::new(0), standalone: true }
    }

    /// Starts the silence count again (at the loop's start).
    pub fn reset(&self) {
        self.last_alive_ns.set(now_ns());
    }

    /// Why the node must stop, if it must.
    #[inline]
    pub fn check(&self) -> Option<StopReason> {
        let control = self.control?;
        let now = now_ns();
        match in_transport(|| latest(control)).map(|c| c.command) {
            Some(ControlMsg::STOP) => return Some(StopReason::Supervisor),
            Some(_) => self.last_alive_ns.set(now),
            None => {}
        }
        (!self.standalone && now.saturating_sub(self.last_alive_ns.get()) > SUPERVISOR_SILENCE_NS).then_some(StopReason::SupervisorDied)
    }
}
