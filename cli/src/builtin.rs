//! Parameter files compiled into the binary; the same files ship in `plant/params/`.

use std::path::Path;

use skyloop_plant::vehicle_params::VehicleParams;
use skyloop_plant::ParamError;

/// The light bus of `plant/params/light_bus.toml`.
pub const LIGHT_BUS_TOML: &str = include_str!("../../plant/params/light_bus.toml");

/// Loads `path`, or the built-in light bus when `path` is `None`.
pub fn vehicle(path: Option<&Path>) -> Result<VehicleParams, ParamError> {
    match path {
        Some(p) => VehicleParams::load(p),
        None => {
            let name = Path::new("plant/params/light_bus.toml (built in)");
            VehicleParams::parse(name, LIGHT_BUS_TOML)
        }
    }
}
