//! One module per `skyloop` subcommand.

pub mod a2l;
pub mod bench;
pub mod bus;
pub mod candump;
pub mod compare;
pub mod damper_bench;
pub mod export;
pub mod export_fmu;
pub mod mcap_recover;
pub mod replay;
pub mod report;
pub mod road;
pub mod run;
pub mod simulate;
pub mod test;
pub mod train;

use std::fs::File;
use std::io::BufWriter;
use std::path::Path;

use anyhow::{bail, Context, Result};

/// A progress bar of `n` steps named `unit` on a terminal; hidden when stderr is
/// not one or under CI, so logs stay plain.
pub fn progress(n: u64, unit: &str) -> indicatif::ProgressBar {
    use std::io::IsTerminal;
    if !std::io::stderr().is_terminal() || std::env::var_os("CI").is_some() {
        return indicatif::ProgressBar::hidden();
    }
    let bar = indicatif::ProgressBar::new(n);
    let template = format!("{{bar:30}} {{pos}}/{{len}} {unit} {{elapsed}} {{msg}}");
    bar.set_style(
        indicatif::ProgressStyle::with_template(&template)
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    bar
}

/// Opens `path` for a CSV, naming the file on failure.
pub fn create_csv(path: &Path) -> Result<BufWriter<File>> {
    let f = File::create(path).with_context(|| format!("{}: cannot create", path.display()))?;
    Ok(BufWriter::new(f))
}

/// Makes sure `dir` exists and takes files, before any long work.
pub fn check_writable(dir: &Path) -> Result<()> {
    std::fs::create_dir_all(dir).with_context(|| format!("{}: cannot create", dir.display()))?;
    let probe = dir.join(".skyloop-write-check");
    std::fs::write(&probe, b"").with_context(|| format!("{}: cannot write here", dir.display()))?;
    let _ = std::fs::remove_file(probe);
    Ok(())
}

/// A command-line number that must lie in `[lo, hi]`.
pub fn within_arg(flag: &str, v: f64, lo: f64, hi: f64) -> Result<f64> {
    if !(v.is_finite() && (lo..=hi).contains(&v)) {
        bail!(
            "{flag}: must lie in [{lo}, {hi}], got {}",
            skyloop_core::numbers::exact(v)
        );
    }
    Ok(v)
}
