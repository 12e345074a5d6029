//! Numbers as people read them. Three forms, each for one place:
//! [`exact`] in error messages (the value as given, round-trippable),
//! [`significant`] where a value is compared with a bound (five significant
//! digits), and [`column()`] in tables (integers plain, fixed decimals else).

/// Every digit, in exponent form when very large or small: `0.1`, `1e-9`.
pub fn exact(v: f64) -> String {
    let a = v.abs();
    if v.is_finite() && a != 0.0 && !(1e-4..1e15).contains(&a) {
        format!("{v:e}")
    } else {
        v.to_string()
    }
}

/// Five significant digits: `27.500`, `1.2346e-5`, `1.2346e7`.
pub fn significant(x: f64) -> String {
    if x == 0.0 || !x.is_finite() {
        return format!("{x}");
    }
    if x.abs() < 1e-4 || x.abs() >= 1e6 {
        return format!("{x:.4e}");
    }
    let digits = (4 - x.abs().log10().floor() as i32).max(0) as usize;
    format!("{x:.digits$}")
}

/// A table cell: `-` for nothing, whole numbers plain, one decimal from 100,
/// four below.
pub fn column(v: Option<f64>) -> String {
    match v {
        None => "-".into(),
        Some(x) if x == x.trunc() && x.abs() < 1e9 => format!("{x:.0}"),
        Some(x) if x.abs() >= 100.0 => format!("{x:.1}"),
        Some(x) => format!("{x:.4}"),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_form_reads_as_its_place_needs() {
        assert_eq!(exact(0.1), "0.1");
        assert_eq!(exact(1e-9), "1e-9");
        assert_eq!(significant(27.5), "27.500");
        assert_eq!(significant(0.0000123456), "1.2346e-5");
        assert_eq!(significant(-1234.5678), "-1234.6");
        assert_eq!(column(None), "-");
        assert_eq!(column(Some(3.0)), "3");
        assert_eq!(column(Some(123.456)), "123.5");
        assert_eq!(column(Some(0.123456)), "0.1235");
    }
}
