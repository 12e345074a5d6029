//! The CAN link: SocketCAN sockets, frames defined by `io/dbc/skyloop.dbc`,
//! E2E protection, and bus-load figures.
//!
//! - [`bench`](mod@bench): the bench's end of a device under test's bus: due messages
//!   encoded from the plant, the ECU's decoded and judged.
//! - [`candump`]: recorded frames as can-utils log lines (`candump -L`), for `canplayer`.
//! - [`codec`]: signal packing from a DBC file parsed by can-dbc.
//! - [`e2e`]: alive counter and CRC-8 SAE J1850, and the receiver's counters.
//! - [`protection`]: E2E protection chosen per message: skyloop's, AUTOSAR
//!   Profiles 1 and 2, or a supplier's counter and CRC-8.
//! - [`protocol`]: skyloop's sensor and command messages, classic and CAN FD.
//! - [`plan`]: a device under test's own DBC resolved against the schedule's
//!   mapping: the residual bus, the command, periods and protection.
//! - [`units`]: DBC units and their SI factors.
//! - [`socket`]: a CAN_RAW socket with kernel receive timestamps and errors that
//!   name the interface.

pub mod bench;
pub mod candump;
pub mod codec;
pub mod e2e;
pub mod plan;
pub mod protection;
pub mod protocol;
pub mod socket;
pub mod units;

/// The DBC file shipped with skyloop.
pub const SKYLOOP_DBC: &str = include_str!("../../dbc/skyloop.dbc");
