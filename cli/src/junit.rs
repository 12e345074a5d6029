//! JUnit XML of a `skyloop test` run (quick-junit): one test case per case,
//! its failure listing every failed expectation, its folder in system-out.

use std::path::Path;
use std::time::Duration;

use anyhow::{Context, Result};
use quick_junit::{NonSuccessKind, Report, TestCase, TestCaseStatus, TestSuite};

use skyloop_core::numbers::column;
use skyloop_suite::Outcome;

/// Writes the report of `outcomes` to `path`.
pub fn write(path: &Path, outcomes: &[Outcome], elapsed: Duration) -> Result<()> {
    let mut report = Report::new("skyloop");
    report.set_time(elapsed);
    let mut names: Vec<&str> = outcomes.iter().map(|o| o.suite.as_str()).collect();
    names.dedup();
    for suite in names {
        let mut ts = TestSuite::new(suite);
        for o in outcomes.iter().filter(|o| o.suite == suite) {
            let status = if o.passed() {
                TestCaseStatus::success()
            } else {
                let failed: Vec<String> = o
                    .verdicts
                    .iter()
                    .filter(|v| !v.pass)
                    .map(|v| {
                        format!(
                            "{}: {} measured {}, bound {}: {}",
                            v.name,
                            v.metric,
                            column(v.measured),
                            v.bound,
                            v.failure.as_deref().unwrap_or("")
                        )
                    })
                    .collect();
                let mut st = TestCaseStatus::non_success(NonSuccessKind::Failure);
                let message = match &o.error {
                    Some(e) => format!("the run failed: {e}"),
                    None => format!(
                        "{} of {} expectations failed: {}",
                        failed.len(),
                        o.verdicts.len(),
                        failed.first().cloned().unwrap_or_default()
                    ),
                };
                st.set_message(xml_text(&message));
                st.set_description(xml_text(&failed.join("\n")));
                st
            };
            let mut tc = TestCase::new(o.name.as_str(), status);
            tc.set_classname(format!("{suite}.{}", o.mode.name()));
            tc.set_time(Duration::from_secs_f64(o.wall_s));
            let lines: Vec<String> = o
                .verdicts
                .iter()
                .map(|v| {
                    format!(
                        "{} {} = {} ({})",
                        if v.pass { "ok" } else { "FAIL" },
                        v.metric,
                        column(v.measured),
                        v.bound
                    )
                })
                .collect();
            tc.set_system_out(xml_text(&format!(
                "case index: {}\nrun folder: {}\n{}",
                o.index,
                o.folder.display(),
                lines.join("\n")
            )));
            ts.add_test_case(tc);
        }
        report.add_test_suite(ts);
    }
    let text = report
        .to_string()
        .context("cannot serialise the JUnit report")?;
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir)
            .with_context(|| format!("{}: cannot create", dir.display()))?;
    }
    Ok(skyloop_suite::write_replacing(path, text.as_bytes())?)
}

/// `s` without the characters XML 1.0 forbids (most control characters, the
/// surrogates, U+FFFE and U+FFFF), which no escape can carry and which make
/// readers such as `xml.etree` and junitparser refuse the whole file.
fn xml_text(s: &str) -> String {
    s.chars().filter(|&c| matches!(c, '\t' | '\n' | '\r' | '\u{20}'..='\u{D7FF}' | '\u{E000}'..='\u{FFFD}' | '\u{10000}'..='\u{10FFFF}')).collect()
}

#[cfg(test)]
mod tests {
    #[test]
    fn characters_xml_forbids_are_dropped() {
        assert_eq!(
            super::xml_text("a\u{FFFF}b\u{FFFE}c\u{1}d\te\u{10000}"),
            "abcd\te\u{10000}"
        );
    }
}
