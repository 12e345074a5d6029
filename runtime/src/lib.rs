//! skyloop-runtime: the executor of a skyloop run. It owns time, tasks,
//! processes and statistics. It runs what a schedule (crate
//! `skyloop-schedule`, below it: run files, loaded in two phases and
//! resolved once per run) says; the suite runner (crate `skyloop-suite`), the
//! benches (crate `skyloop-bench`) and the `skyloop` command (crate
//! `skyloop-cli`) are layers on top.
//!
//! - [`closed_loop`]: the plant task and the controller task, the two loops
//!   that step them, generic over a pacing (periodic or lockstep), a link
//!   and a clock, and the one-process run ([`closed_loop::simulate`]).
//! - [`node`]: the plant and controller processes, the shells around those
//!   loops, with their links over shared memory and CAN.
//! - [`can_wire`]: the CAN wire model (codecs, bus load, faults), once for
//!   the live bus and for replay.
//! - [`supervisor`]: spawns, starts, watches and summarises the two nodes.
//! - [`error`]: the executor's one error type, [`error::RunError`].
//! - [`rt`]: clock, absolute sleeps and real-time set-up; [`timing`]:
//!   histograms; [`alloc_count`]: proof that the loops allocate nothing;
//!   [`ride`]: ride and handling figures.
//! - [`calibrate`]: the controller's tunables as the XCP slave serves them,
//!   and a change's way to the controller, the recording and replay;
//!   [`calibrate::a2l`]: the slave's A2L.
//! - [`replay`]: a run again from its decisions; [`misses`]: each deadline
//!   miss given its cause from what the nodes timed; [`planted`]: regressions
//!   planted on purpose, for the tests of the realtime verdicts.
#![warn(missing_docs)]

pub mod alloc_count;
pub mod calibrate;
pub use calibrate::a2l;
pub mod can_wire;
pub mod closed_loop;
pub mod decisions;
pub mod error;
pub mod misses;
pub mod node;
pub mod planted;
pub mod replay;
pub mod ride;
pub mod rt;
pub mod supervisor;
pub mod timing;
