//! The XCP slave (ASAM MCD-1 XCP on Ethernet, UDP): measurement of every
//! recorded field, DAQ lists on the plant's cycle and the controller's
//! period, and calibration of the controller's tunables while the loop runs.
//!
//! - [`packet`]: command codes, error codes, the Ethernet framing.
//! - [`slave`]: the protocol layer, a table of commands over a [`slave::Memory`].
//! - [`daq`]: dynamic DAQ lists and the DTOs an event makes.
//! - [`map`]: skyloop's addresses: the recorded fields and the tunables.
//! - [`server`]: the UDP transport in its own thread, fed by the recorder's.

pub mod daq;
pub mod map;
pub mod packet;
pub mod server;
pub mod slave;

pub use server::{MakePublish, Publish, ServeError, Xcp, XcpOptions, XcpStats, EVENTS};
