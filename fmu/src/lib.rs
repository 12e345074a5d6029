//! FMUs as skyloop models, through the `fmi` crate (FMI 3.0 and 2.0,
//! co-simulation, or model exchange integrated here by fixed-step RK4):
//!
//! - [`Fmu`]: an FMU opened and its variables read from `modelDescription.xml`;
//!   [`Instance`] one instance of it, stepped at a fixed communication step;
//! - [`Spec`]: what a schedule says of an FMU (its file, the renaming of
//!   skyloop's signal names to the FMU's variables, start values);
//! - [`FmuLaw`]: a virtual-ECU FMU as a [`skyloop_controller::ControlLaw`],
//!   under skyloop's fail-safe;
//! - [`FmuPlant`]: a plant FMU stepped under the four damper currents, giving
//!   the sensor channels' true values and whatever ride signals it has
//!   ([`SIGNALS`]);
//! - [`host`]: Python's library, loaded for an FMU built by pythonfmu before
//!   its code, and what was loaded ([`host::notes`]).
//!
//! An archive is unpacked within a budget ([`MAX_UNPACKED_BYTES`],
//! [`MAX_MEMBERS`], [`MAX_DESCRIPTION_BYTES`]), its links refused. Every
//! error names the FMU, the member or variable, and the FMI status.

mod archive;
mod error;
mod exchange;
pub mod host;
mod law;
mod model;
mod plant;
mod spec;

pub use archive::{MAX_DESCRIPTION_BYTES, MAX_MEMBERS, MAX_UNPACKED_BYTES};
pub use error::FmuError;
pub use law::{FmuLaw, LawBinding};
pub use model::{Causality, Fmu, Instance, Type, Variable};
pub use plant::{signal, FmuPlant, PlantBinding, SIGNALS, SIGNAL_COUNT};
pub use spec::{Spec, CURRENT_OUTPUTS, VALID_INPUT};
