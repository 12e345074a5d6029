//! The damper command: what the controller answers to a sensor frame.

use crate::corner::CORNERS;
use crate::failsafe::FailsafeCode;

/// Four damper currents and the fail-safe state, answering one sensor frame.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct DamperCommand {
    /// The sensor cycle this command answers.
    pub answers_cycle: u64,
    /// Damper current commands (A), fl, fr, rl, rr.
    pub current_cmd_a: [f64; CORNERS],
    /// Set while the sender's fail-safe holds the passive current.
    pub failsafe: Option<FailsafeCode>,
}
