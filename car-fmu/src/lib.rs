//! skyloop's car as an FMI 3.0 co-simulation FMU (`skyloop export-fmu`).
//!
//! - [`model`]: the model inside the FMU, its variables and its step, on the
//!   `fmi-export` crate's C API; built as this crate's `cdylib`.
//! - [`signals`]: each output's unit and description.
//! - [`bundle`]: writes the `.fmu`: `modelDescription.xml`, the library under
//!   `binaries/x86_64-linux/`, and the schedule with every file it names under
//!   `resources/`.

pub mod bundle;
pub mod model;
pub mod signals;

fmi_export::export_fmu!(model::SkyloopCar);
