//! skyloop-io: everything that crosses a process or a bus.
//!
//! - [`can`]: SocketCAN with DBC-defined frames and E2E protection.
//! - [`messages`]: the fixed-size `#[repr(C)]` sensor frame, damper command, run
//!   control and heartbeat.
//! - [`shm`]: the iceoryx2 publish-subscribe services of a run, scoped by run id.
//! - [`topics`]: the recorded message of each MCAP topic, with its JSON Schema
//!   generated from the type; [`proto`]: their protobuf twins, the default
//!   encoding of recordings.
//! - [`mcap_read`]: reading a damaged or hostile recording without aborting;
//!   [`mdf4`]: a recording as ASAM MDF 4, for measurement tools.
//! - [`record`]: the MCAP recorder, a non-real-time thread fed by a bounded
//!   lock-free queue, which also feeds the [`live`] view (Foxglove over
//!   WebSocket) and the [`xcp`] slave (measurement, DAQ and calibration).
//!
//! It knows no physics: it moves the numbers of `skyloop-core`'s frames and commands.
#![warn(missing_docs)]

pub mod can;
pub mod live;
pub mod mcap_read;
pub mod mdf4;
pub mod messages;
pub mod proto;
pub mod record;
pub mod shm;
pub mod topics;
pub mod xcp;
/// prost, for readers of the protobuf topics.
pub use prost;
