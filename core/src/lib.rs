//! skyloop-core: the vocabulary every side of a skyloop run shares.
//!
//! - [`channel`]: the sensor [`channel::Channel`]s and the [`channel::SensorFrame`] the
//!   plant's sensors fill and the controller reads.
//! - [`command`]: the [`command::DamperCommand`] the controller sends back.
//! - [`corner`]: the four corners, always in the order fl, fr, rl, rr.
//! - [`failsafe`]: the [`failsafe::FailsafeCode`] carried with every command.
//! - [`files`]: writing one named file whole, never through a link or over a device.
//! - [`numbers`]: numbers as error messages, bounds and tables show them.
//! - [`params`]: loading TOML files in two phases, with errors naming file, line and key.
//! - [`signals`]: the plant's signals by name and unit, the sensor channels first.
//!
//! It knows no physics, transport or clock: `plant`, `controller` and `io` all
//! stand on it, and none of them on each other.
#![warn(missing_docs)]

pub mod channel;
pub mod command;
pub mod corner;
pub mod failsafe;
pub mod files;
pub mod numbers;
pub mod params;
pub mod signals;

pub use params::ParamError;
