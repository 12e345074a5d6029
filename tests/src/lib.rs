//! Helpers shared by skyloop's integration tests: the shipped parameter files and
//! small statistics that the tests compute independently of the code under test.

use std::path::PathBuf;

use skyloop_controller::calibration::Calibration;
use skyloop_plant::damper::MrParams;
use skyloop_plant::vehicle_params::VehicleParams;

/// `plant/params/<name>`.
pub fn param_path(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../plant/params")
        .join(name)
}

/// The shipped light bus.
pub fn light_bus() -> VehicleParams {
    VehicleParams::load(&param_path("light_bus.toml")).expect("light_bus.toml loads")
}

/// The paper's Table 1 damper.
pub fn table1() -> MrParams {
    MrParams::load(&param_path("mr_damper_paper_table1.toml")).expect("table 1 loads")
}

/// The Spencer et al. 1997 damper.
pub fn spencer() -> MrParams {
    MrParams::load(&param_path("mr_damper_spencer1997.toml")).expect("spencer loads")
}

/// The shipped ECU calibration (`controller/params/ecu_light_bus.toml`).
pub fn ecu_calibration() -> Calibration {
    let path =
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../controller/params/ecu_light_bus.toml");
    Calibration::load(&path).expect("ecu_light_bus.toml loads")
}

/// The shipped ECU calibration with the plant damper `mr` as its damper map,
/// written out as a calibration file would state it.
pub fn ecu_calibration_for(mr: &MrParams) -> Calibration {
    let path =
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../controller/params/ecu_light_bus.toml");
    let text = std::fs::read_to_string(&path).expect("ecu_light_bus.toml reads");
    let head = &text[..text.find("[damper]").expect("a [damper] table")];
    let list = |c: &[f64]| {
        format!(
            "[{}]",
            c.iter()
                .map(|x| format!("{x:e}"))
                .collect::<Vec<_>>()
                .join(", ")
        )
    };
    let damper = format!(
        "[damper]\na = {:e}\nbeta_per_m2 = {:e}\ngamma_per_m2 = {:e}\nk0_n_per_m = {:e}\nk1_n_per_m = {:e}\neta_per_s = {:e}\ncurrent_max_a = {:e}\nalpha_n_per_m = {}\nc0_ns_per_m = {}\nc1_ns_per_m = {}\n",
        mr.a, mr.beta_per_m2, mr.gamma_per_m2, mr.k0_n_per_m, mr.k1_n_per_m, mr.eta_per_s, mr.current_max_a,
        list(mr.alpha_n_per_m.coeffs()), list(mr.c0_ns_per_m.coeffs()), list(mr.c1_ns_per_m.coeffs()),
    );
    Calibration::parse(&path, &format!("{head}{damper}")).expect("the calibration parses")
}

/// Root mean square.
pub fn rms(x: &[f64]) -> f64 {
    (x.iter().map(|v| v * v).sum::<f64>() / x.len().max(1) as f64).sqrt()
}

/// Least-squares line `y = a + b x`, returned as `(a, b)`.
pub fn fit_line(x: &[f64], y: &[f64]) -> (f64, f64) {
    let n = x.len() as f64;
    let mx = x.iter().sum::<f64>() / n;
    let my = y.iter().sum::<f64>() / n;
    let sxy: f64 = x.iter().zip(y).map(|(a, b)| (a - mx) * (b - my)).sum();
    let sxx: f64 = x.iter().map(|a| (a - mx) * (a - mx)).sum();
    let b = sxy / sxx;
    (my - b * mx, b)
}
