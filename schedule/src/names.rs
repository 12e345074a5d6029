//! The one rule for names that become file and folder names (a schedule's or
//! suite's `name`, a case's, the names a sweep derives): a single relative
//! path component, so that joining it to an output folder stays inside it,
//! and text that needs no escaping in HTML, XML, a URL or a shell.

/// The longest name: a report joins a suite's and a case's names into one
/// file name, and file systems stop at 255 bytes.
pub const MAX_NAME_BYTES: usize = 100;

/// Characters a name may hold besides ASCII letters and digits.
const OTHER: &str = "_-.+=";

/// Whether `name` may name a folder: 1 to [`MAX_NAME_BYTES`] of ASCII
/// letters, digits and `_-.+=`, not starting with a dot (no `.`, `..` or
/// hidden folder). The reason when not.
pub fn check(name: &str) -> Result<(), String> {
    if name.is_empty() {
        return Err("must not be empty (it names a folder)".into());
    }
    if name.len() > MAX_NAME_BYTES {
        return Err(format!(
            "is {} bytes long; at most {MAX_NAME_BYTES} (it names a folder)",
            name.len()
        ));
    }
    if name.starts_with('.') {
        return Err(format!(
            "`{}` starts with a dot; a name is one folder inside the output folder",
            shown(name)
        ));
    }
    if let Some(ch) = name
        .chars()
        .find(|&ch| !(ch.is_ascii_alphanumeric() || OTHER.contains(ch)))
    {
        return Err(format!(
            "`{}` holds {ch:?}; use letters, digits and `{OTHER}` (it names a folder)",
            shown(name)
        ));
    }
    Ok(())
}

/// A name made from text that is not one (a file's stem): every character the
/// rule refuses becomes `_`, cut to the longest name.
pub fn from_text(text: &str) -> String {
    let mut name: String = text
        .chars()
        .map(|ch| {
            if ch.is_ascii_alphanumeric() || OTHER.contains(ch) {
                ch
            } else {
                '_'
            }
        })
        .collect();
    if name.starts_with('.') || name.is_empty() {
        name.insert(0, '_');
    }
    name.truncate(MAX_NAME_BYTES);
    name
}

/// A name as an error message may show it: printable, and not too long.
fn shown(name: &str) -> String {
    name.chars().take(60).flat_map(char::escape_debug).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_that_escape_inject_or_overflow_are_refused() {
        for good in [
            "ride",
            "ride_grade_b_80kmh",
            "regression-can",
            "ride.law=skyhook.seed=3",
            "a+b",
        ] {
            assert_eq!(check(good), Ok(()), "{good}");
        }
        for bad in [
            "",
            ".",
            "..",
            "../x",
            "/tmp/victim",
            "a/b",
            "a\\b",
            ".hidden",
            "s\"><img src=x onerror=alert(1)>",
            "a b",
            "\u{FFFF}",
            "é",
        ] {
            assert!(check(bad).is_err(), "{bad:?}");
        }
        assert!(check(&"x".repeat(MAX_NAME_BYTES)).is_ok());
        assert!(check(&"x".repeat(MAX_NAME_BYTES + 1))
            .unwrap_err()
            .contains("at most 100"));
    }

    #[test]
    fn any_text_becomes_a_name_the_rule_takes() {
        for text in [
            "my schedule",
            "../../x",
            ".hidden",
            "",
            "s\"><img>",
            &"y".repeat(300),
        ] {
            assert_eq!(
                check(&from_text(text)),
                Ok(()),
                "{text:?} gave {:?}",
                from_text(text)
            );
        }
        assert_eq!(from_text("ride_b"), "ride_b");
    }
}
