//! The units of DBC signals and of plant quantities, and the factor between
//! them: a mapped value goes on the bus in the signal's own unit (km/h, mA,
//! deg/s) and comes off it in SI.

/// What a unit measures.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Dimension {
    /// Acceleration (m/s^2).
    Acceleration,
    /// Angular rate (rad/s).
    AngularRate,
    /// Angular acceleration (rad/s^2).
    AngularAcceleration,
    /// Angle (rad).
    Angle,
    /// Length (m).
    Length,
    /// Speed (m/s).
    Speed,
    /// Electric current (A).
    Current,
    /// Force (N).
    Force,
    /// A plain number: a code, a flag, a count.
    None,
}

impl Dimension {
    /// Its SI unit, as printed.
    pub fn si(self) -> &'static str {
        match self {
            Dimension::Acceleration => "m/s^2",
            Dimension::AngularRate => "rad/s",
            Dimension::AngularAcceleration => "rad/s^2",
            Dimension::Angle => "rad",
            Dimension::Length => "m",
            Dimension::Speed => "m/s",
            Dimension::Current => "A",
            Dimension::Force => "N",
            Dimension::None => "(no unit)",
        }
    }
}

/// Standard gravity (m/s^2), for signals in g (CGPM 1901).
const G_MPS2: f64 = 9.806_65;

/// A DBC unit string: what it measures and how many SI units one of it is.
/// `None` for a unit skyloop does not know; an empty unit is a plain number.
pub fn dbc_unit(unit: &str) -> Option<(Dimension, f64)> {
    let deg = std::f64::consts::PI / 180.0;
    Some(match unit.trim() {
        "m/s^2" | "m/s2" | "m/s\u{b2}" | "m/s/s" | "mps2" => (Dimension::Acceleration, 1.0),
        "g" | "G" => (Dimension::Acceleration, G_MPS2),
        "rad/s" | "radps" => (Dimension::AngularRate, 1.0),
        "deg/s" | "\u{b0}/s" | "dps" => (Dimension::AngularRate, deg),
        "rad/s^2" | "rad/s2" | "rad/s\u{b2}" => (Dimension::AngularAcceleration, 1.0),
        "deg/s^2" | "deg/s2" | "\u{b0}/s^2" | "\u{b0}/s\u{b2}" => {
            (Dimension::AngularAcceleration, deg)
        }
        "rad" => (Dimension::Angle, 1.0),
        "deg" | "\u{b0}" => (Dimension::Angle, deg),
        "m" => (Dimension::Length, 1.0),
        "cm" => (Dimension::Length, 1e-2),
        "mm" => (Dimension::Length, 1e-3),
        "m/s" | "mps" => (Dimension::Speed, 1.0),
        "km/h" | "kph" | "kmh" | "km/hr" => (Dimension::Speed, 1.0 / 3.6),
        "A" => (Dimension::Current, 1.0),
        "mA" => (Dimension::Current, 1e-3),
        "N" => (Dimension::Force, 1.0),
        "daN" => (Dimension::Force, 10.0),
        "kN" => (Dimension::Force, 1e3),
        "" => (Dimension::None, 1.0),
        _ => return None,
    })
}

/// What a plant quantity measures, read from the unit at the end of its
/// name (`_mps2`, `_radps`, `_radps2`, `_rad`, `_mps`, `_m`, `_a`, `_n`).
pub fn quantity_dimension(name: &str) -> Dimension {
    let suffixes = [
        ("_mps2", Dimension::Acceleration),
        ("_radps", Dimension::AngularRate),
        ("_radps2", Dimension::AngularAcceleration),
        ("_rad", Dimension::Angle),
        ("_mps", Dimension::Speed),
        ("_m", Dimension::Length),
        ("_a", Dimension::Current),
        ("_n", Dimension::Force),
    ];
    suffixes
        .iter()
        .find(|(s, _)| name.ends_with(s))
        .map(|&(_, d)| d)
        .unwrap_or(Dimension::None)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn common_units_convert_to_si() {
        let close = |u: &str, si: f64| {
            let (_, f) = dbc_unit(u).unwrap();
            assert!((f - si).abs() < 1e-12, "{u}: {f}");
        };
        // 100 km/h is 27.777... m/s; 1 mA is 1e-3 A; 180 deg/s is pi rad/s.
        close("km/h", 27.777_777_777_777_78 / 100.0);
        close("mA", 1e-3);
        close("deg/s", std::f64::consts::PI / 180.0);
        close("g", 9.806_65);
        close("kN", 1e3);
        close("deg/s^2", std::f64::consts::PI / 180.0);
        assert_eq!(dbc_unit("furlong"), None);
        assert_eq!(dbc_unit("").unwrap().0, Dimension::None);
    }

    #[test]
    fn plant_quantities_say_their_unit_in_their_name() {
        assert_eq!(quantity_dimension("accel_fl_mps2"), Dimension::Acceleration);
        assert_eq!(quantity_dimension("speed_mps"), Dimension::Speed);
        assert_eq!(quantity_dimension("tyre_force_fl_n"), Dimension::Force);
        assert_eq!(
            quantity_dimension("roll_accel_radps2"),
            Dimension::AngularAcceleration
        );
        assert_eq!(quantity_dimension("deflection_rr_m"), Dimension::Length);
        assert_eq!(
            quantity_dimension("roll_rate_radps"),
            Dimension::AngularRate
        );
        assert_eq!(quantity_dimension("steer_angle_rad"), Dimension::Angle);
        assert_eq!(quantity_dimension("current_fl_a"), Dimension::Current);
        assert_eq!(quantity_dimension("failsafe"), Dimension::None);
    }
}
