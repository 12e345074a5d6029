//! A case's sweep: every combination of its swept keys' values, each named
//! from its values.

use skyloop_core::params::{Checker, ParamError};

/// The most cases one suite may hold.
pub const MAX_CASES: usize = 20_000;

/// The values of one swept key: an array, or `{ range = [first, last] }` of integers.
fn sweep_values(
    c: &Checker,
    key: &str,
    spec: &toml::Value,
) -> Result<Vec<toml::Value>, ParamError> {
    let field = format!("sweep.{key}");
    let values = match spec {
        toml::Value::Array(a) => a.clone(),
        toml::Value::Table(t) => match (t.len(), t.get("range").and_then(|r| r.as_array()).map(|r| r.as_slice())) {
            (1, Some([toml::Value::Integer(a), toml::Value::Integer(b)])) if a <= b && b - a < MAX_CASES as i64 => (*a..=*b).map(toml::Value::Integer).collect(),
            _ => return Err(c.error(&field, format!("must be `{{ range = [first, last] }}` with integers, first <= last, at most {MAX_CASES} apart"))),
        },
        _ => return Err(c.error(&field, "must be an array of values or `{ range = [first, last] }`")),
    };
    if values.is_empty() {
        return Err(c.error(&field, "has no values"));
    }
    Ok(values)
}

/// A value as a case name shows it: letters, digits and `_.+-` only.
/// A table's part is its values' parts joined by `_`; an array of one value
/// repeated (four equal currents) is that value's.
pub(super) fn name_part(v: &toml::Value) -> String {
    let text = match v {
        toml::Value::String(s) => s.clone(),
        toml::Value::Table(t) => t.values().map(name_part).collect::<Vec<_>>().join("_"),
        toml::Value::Array(a) if !a.is_empty() && a.iter().all(|x| x == &a[0]) => name_part(&a[0]),
        other => other.to_string(),
    };
    text.chars()
        .map(|ch| {
            if ch.is_ascii_alphanumeric() || "_.+-".contains(ch) {
                ch
            } else {
                '_'
            }
        })
        .collect()
}

/// One combination: the case name's suffix and each swept key's value.
pub(super) type Combination = (String, Vec<(String, toml::Value)>);

/// Every combination of a case's swept values, the last key fastest, each with
/// its name suffix. Outside a sweep, one empty combination.
pub(super) fn combinations(
    c: &Checker,
    sweep: &toml::Table,
) -> Result<Vec<Combination>, ParamError> {
    let mut keys: Vec<(&String, Vec<toml::Value>)> = Vec::new();
    let mut count = 1usize;
    for (k, spec) in sweep {
        let v = sweep_values(c, k, spec)?;
        count = count.saturating_mul(v.len());
        keys.push((k, v));
    }
    if count > MAX_CASES {
        return Err(c.error("sweep", format!("gives {count} cases, at most {MAX_CASES}")));
    }
    // Each key is named by its last part, unless two keys share it.
    let last = |k: &str| k.rsplit('.').next().unwrap_or(k).to_string();
    let short: Vec<String> = keys
        .iter()
        .map(|(k, _)| {
            if keys.iter().filter(|(o, _)| last(o) == last(k)).count() > 1 {
                k.to_string()
            } else {
                last(k)
            }
        })
        .collect();
    let mut out = Vec::with_capacity(count);
    for n in 0..count {
        let (mut rest, mut suffix, mut values) = (n, String::new(), Vec::new());
        let mut picked = vec![0usize; keys.len()];
        for i in (0..keys.len()).rev() {
            picked[i] = rest % keys[i].1.len();
            rest /= keys[i].1.len();
        }
        for (i, (k, v)) in keys.iter().enumerate() {
            let value = &v[picked[i]];
            suffix += &format!(".{}={}", short[i], name_part(value));
            values.push((k.to_string(), value.clone()));
        }
        out.push((suffix, values));
    }
    Ok(out)
}
