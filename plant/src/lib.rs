//! skyloop-plant: the vehicle under test.
//!
//! A full-car model of a light bus with four dampers, stepped at a fixed 1 ms
//! with internal substeps, and everything around it that a HIL bench feeds in or
//! reads out:
//!
//! - [`vehicle`]: the [`vehicle::Plant`] and its [`vehicle::State`] and [`vehicle::Input`];
//!   [`vehicle_params`]: the parameter file it is built from.
//! - [`damper`]: the Spencer MR damper, a passive baseline and the sine damper bench.
//! - [`road`]: ISO 8608 random roads, bumps, potholes, sine roads under four tracks.
//! - [`manoeuvre`]: steering (straight, sine steer, the paper's snaking test) and the
//!   [`manoeuvre::Scenario`] that builds each step's input.
//! - [`tyre`]: the Magic Formula lateral tyre with its load dependence and relaxation length.
//! - [`sensors`]: the bench's sensors with noise, bias, quantisation and faults.
//! - [`spectrum`]: Welch PSD estimates for checking roads and ride;
//!   [`comfort`]: the ISO 2631-1 Wk weighting.
//!
//! It is a pure library: no processes, transports or clocks. Stepping allocates
//! nothing and is bit-for-bit deterministic.
#![warn(missing_docs)]

pub mod comfort;
pub mod damper;
pub mod manoeuvre;
pub mod poly;
pub mod road;
pub mod sensors;
pub mod spectrum;
pub mod tyre;
pub mod vehicle;
pub mod vehicle_params;

pub use skyloop_core::params::{self, ParamError};
