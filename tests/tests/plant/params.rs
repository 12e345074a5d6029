//! Bad parameter files give one clear error naming the file and the key.

use std::path::Path;

use skyloop_plant::damper::MrParams;
use skyloop_plant::vehicle_params::VehicleParams;
use skyloop_tests::param_path;

fn table1_text() -> String {
    std::fs::read_to_string(param_path("mr_damper_paper_table1.toml")).unwrap()
}

fn bus_text() -> String {
    std::fs::read_to_string(param_path("light_bus.toml")).unwrap()
}

fn mr_error(text: &str) -> String {
    MrParams::parse(Path::new("dampers/bad.toml"), text)
        .unwrap_err()
        .to_string()
}

fn bus_error(text: &str) -> String {
    VehicleParams::parse(Path::new("vehicles/bad.toml"), text)
        .unwrap_err()
        .to_string()
}

fn replace_line(text: &str, key: &str, line: &str) -> String {
    text.lines()
        .map(|l| {
            if l.starts_with(&format!("{key} =")) {
                line.to_string()
            } else {
                l.to_string()
            }
        })
        .collect::<Vec<_>>()
        .join("\n")
}

#[test]
fn shipped_files_load() {
    skyloop_tests::light_bus();
    skyloop_tests::table1();
    skyloop_tests::spencer();
}

#[test]
fn missing_key_is_named() {
    let e = mr_error(&replace_line(&table1_text(), "k0_n_per_m", ""));
    assert!(
        e.contains("dampers/bad.toml") && e.contains("missing field `k0_n_per_m`"),
        "{e}"
    );
}

#[test]
fn wrong_type_is_named() {
    let e = mr_error(&replace_line(
        &table1_text(),
        "eta_per_s",
        "eta_per_s = \"fast\"",
    ));
    let line = table1_text()
        .lines()
        .position(|l| l.starts_with("eta_per_s"))
        .unwrap()
        + 1;
    assert!(
        e.contains(&format!(
            "dampers/bad.toml:{line}: key `eta_per_s`: invalid type: string \"fast\", expected f64"
        )),
        "{e}"
    );
}

#[test]
fn nan_is_named() {
    let e = mr_error(&replace_line(&table1_text(), "a", "a = nan"));
    assert!(
        e.starts_with("dampers/bad.toml:")
            && e.ends_with(": key `a`: must be a finite number, got NaN"),
        "{e}"
    );
    let e = mr_error(&replace_line(
        &table1_text(),
        "c0_ns_per_m",
        "c0_ns_per_m = [2.0e3, nan]",
    ));
    assert!(e.contains("key `c0_ns_per_m[1]`"), "{e}");
}

#[test]
fn non_positive_current_max_is_named() {
    let e = mr_error(&replace_line(
        &table1_text(),
        "current_max_a",
        "current_max_a = 0.0",
    ));
    let line = table1_text()
        .lines()
        .position(|l| l.starts_with("current_max_a"))
        .unwrap()
        + 1;
    assert_eq!(
        e,
        format!("dampers/bad.toml:{line}: key `current_max_a`: must lie in [0.01, 20], got 0")
    );
}

#[test]
fn unknown_key_is_named() {
    let e = mr_error(&format!("{}\nalpha_per_volt = 3.0\n", table1_text()));
    assert!(e.contains("unknown field `alpha_per_volt`"), "{e}");
}

#[test]
fn negative_mass_is_named() {
    let e = bus_error(&replace_line(
        &bus_text(),
        "sprung_mass_kg",
        "sprung_mass_kg = -2800.0",
    ));
    let line = bus_text()
        .lines()
        .position(|l| l.starts_with("sprung_mass_kg"))
        .unwrap()
        + 1;
    assert_eq!(e, format!("vehicles/bad.toml:{line}: key `body.sprung_mass_kg`: must lie in [100, 50000], got -2800"));
}

#[test]
fn bad_axle_value_names_its_table() {
    let text = bus_text();
    // Only the rear table's tyre stiffness: the second occurrence.
    let idx = text.rfind("tyre_stiffness_n_per_m = 300000.0").unwrap();
    let bad = format!(
        "{}tyre_stiffness_n_per_m = -1.0{}",
        &text[..idx],
        &text[idx + "tyre_stiffness_n_per_m = 300000.0".len()..]
    );
    let e = bus_error(&bad);
    let line = bad
        .lines()
        .position(|l| l.starts_with("tyre_stiffness_n_per_m = -1.0"))
        .unwrap()
        + 1;
    assert_eq!(e, format!("vehicles/bad.toml:{line}: key `rear.tyre_stiffness_n_per_m`: must lie in [10000, 100000000], got -1"));
}

#[test]
fn unreadable_file_is_named() {
    let e = MrParams::load(Path::new("/nonexistent/damper.toml"))
        .unwrap_err()
        .to_string();
    assert!(
        e.starts_with("/nonexistent/damper.toml: cannot read"),
        "{e}"
    );
}
