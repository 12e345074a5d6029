//! What a loop says to whoever runs it, and hears back: its heartbeat out,
//! a stop in. The nodes answer to their supervisor ([`crate::node`]); a loop
//! in one process answers to nobody ([`Unsupervised`]).

use super::pacing::StopReason;

/// The run control a loop is handed.
pub trait RunControl {
    /// Says the loop is in `state` (`HeartbeatMsg::RUNNING`, `DONE`) at
    /// `cycle`, with its wake-up p99 so far and its deadline misses.
    fn heartbeat(&self, state: u32, cycle: u64, p99_wake_us: f64, misses: u64);
    /// Why the loop must stop, if it must (a STOP, a dead supervisor).
    fn check(&self) -> Option<StopReason>;
    /// Starts counting the supervisor's silence again (at the loop's start).
    fn reset(&self);
}

/// No supervisor: the loop runs in the process that called it.
pub struct Unsupervised;

impl RunControl for Unsupervised {
    fn heartbeat(&self, _state: u32, _cycle: u64, _p99_wake_us: f64, _misses: u64) {}
    fn check(&self) -> Option<StopReason> {
        None
    }
    fn reset(&self) {}
}

/// A loop's heartbeat while it runs: every this many cycles (plant) or activations (controller).
pub const HEARTBEAT_EVERY: u64 = 100;
