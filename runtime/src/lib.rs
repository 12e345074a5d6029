//! skyloop-runtime: the executor of a skyloop run. It owns time, tasks,
//! processes and statistics; the `skyloop` command (crate `skyloop-cli`) is a
//! thin layer on top.
//!
//! - [`schedule`]: run files, loaded in two phases and resolved once per run.
//! - [`closed_loop`]: the plant task and the controller task, and the
//!   one-process loop that steps them ([`closed_loop::simulate`]).
//! - [`node`]: the plant and controller processes, built from a pacing
//!   ([`node::pacing`]: clock or lockstep) and a link ([`node::link`]: shared
//!   memory or CAN).
//! - [`supervisor`]: spawns, starts, watches and summarises the two nodes.
//! - [`error`]: the executor's one error type, [`error::RunError`].
//! - [`rt`]: clock, absolute sleeps and real-time set-up; [`timing`]:
//!   histograms; [`alloc_count`]: proof that the loops allocate nothing;
//!   [`ride`]: ride and handling figures; [`stats`]: means and confidence
//!   intervals over a sweep's seeds.
//! - [`calibrate`]: the controller's tunables as the XCP slave serves them,
//!   and a change's way to the controller, the recording and replay;
//!   [`a2l`]: the slave's A2L.
//! - [`suite`]: `skyloop test`'s runner, records, baselines and statistics;
//!   [`replay`]: a run again from its decisions; [`bench`]: what `skyloop
//!   bench` measures.
#![warn(missing_docs)]

pub mod a2l;
pub mod alloc_count;
pub mod bench;
pub mod calibrate;
pub mod closed_loop;
pub mod decisions;
pub mod error;
pub mod names;
pub mod node;
pub mod replay;
pub mod ride;
pub mod rt;
pub mod schedule;
pub mod stats;
pub mod suite;
pub mod supervisor;
pub mod timing;
pub mod verdict;
