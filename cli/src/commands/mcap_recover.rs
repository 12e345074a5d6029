//! `skyloop mcap-recover`: makes a killed run's recording whole again.
//!
//! The recorder closes a chunk at least every second, so a run that is killed
//! (SIGKILL, power loss) leaves every chunk but the last readable; what it cannot
//! leave is the summary and the footer that indexed readers (the Python `mcap`
//! reader's `make_reader`, Foxglove) start from. A streaming read recovers every
//! message up to the cut; this command writes them again, schemas and channels
//! included, into a complete, indexed file.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use clap::Args;

/// Arguments of `skyloop mcap-recover`.
#[derive(Debug, Args)]
pub struct RecoverArgs {
    /// The damaged recording.
    pub file: PathBuf,
    /// Where to write the whole one (default: FILE with `.recovered.mcap`).
    #[arg(long, value_name = "FILE")]
    pub out: Option<PathBuf>,
}

/// Runs the command. A file that is not an MCAP recording is an error (exit 2);
/// a damaged one gives back what stands before its first bad record.
pub fn run(args: &RecoverArgs) -> Result<()> {
    let bytes =
        skyloop_io::mcap_read::read_recording(&args.file).map_err(|why| anyhow::anyhow!(why))?;
    let out = args
        .out
        .clone()
        .unwrap_or_else(|| args.file.with_extension("recovered.mcap"));
    if same_file(&out, &args.file) {
        bail!(
            "--out {}: write the recovered file beside the damaged one, not over it",
            out.display()
        );
    }
    // Written under a temporary name and renamed: a failure leaves no half file where --out points.
    let tmp = out.with_extension("mcap.part");
    let result = write_recovered(&bytes, &tmp).and_then(|(messages, channels, cut)| {
        std::fs::rename(&tmp, &out).with_context(|| format!("{}: cannot write", out.display()))?;
        Ok((messages, channels, cut))
    });
    let (messages, channels, cut) = result.inspect_err(|_| {
        let _ = std::fs::remove_file(&tmp);
    })?;
    if let (0, Some(why)) = (messages, &cut) {
        let _ = std::fs::remove_file(&out);
        bail!(
            "{}: no message could be recovered ({why})",
            args.file.display()
        );
    }
    match cut {
        Some(why) => eprintln!("mcap-recover: {messages} messages on {channels} channels kept; the file was cut there ({why})"),
        None => eprintln!("mcap-recover: {messages} messages on {channels} channels; the file was whole"),
    }
    eprintln!("mcap-recover: wrote {}", out.display());
    Ok(())
}

/// Whether two paths name one file (or `out` would land on `file`): compared
/// canonically, `out`'s folder resolved where `out` itself does not exist yet.
fn same_file(out: &Path, file: &Path) -> bool {
    let canon = |p: &Path| {
        std::fs::canonicalize(p).ok().or_else(|| {
            let dir = p
                .parent()
                .filter(|d| !d.as_os_str().is_empty())
                .unwrap_or(Path::new("."));
            Some(std::fs::canonicalize(dir).ok()?.join(p.file_name()?))
        })
    };
    match (canon(out), canon(file)) {
        (Some(a), Some(b)) => a == b,
        _ => out == file,
    }
}

fn write_recovered(bytes: &[u8], tmp: &Path) -> Result<(u64, usize, Option<String>)> {
    let file =
        std::fs::File::create(tmp).with_context(|| format!("{}: cannot create", tmp.display()))?;
    let mut w = mcap::WriteOptions::new()
        .compression(Some(mcap::Compression::Zstd))
        .profile("")
        .create(std::io::BufWriter::new(file))
        .with_context(|| format!("{}: cannot write", tmp.display()))?;
    let mut channels: HashMap<u16, u16> = HashMap::new();
    let mut failed: Option<anyhow::Error> = None;
    let (messages, cut) = skyloop_io::mcap_read::for_each_message(bytes, |m| {
        if failed.is_some() {
            return;
        }
        let written = (|| -> Result<()> {
            let id = match channels.get(&m.channel.id) {
                Some(id) => *id,
                None => {
                    let schema = match &m.channel.schema {
                        Some(s) => w.add_schema(&s.name, &s.encoding, &s.data)?,
                        None => 0,
                    };
                    let id = w.add_channel(
                        schema,
                        &m.channel.topic,
                        &m.channel.message_encoding,
                        &m.channel.metadata,
                    )?;
                    channels.insert(m.channel.id, id);
                    id
                }
            };
            let header = mcap::records::MessageHeader {
                channel_id: id,
                sequence: m.sequence,
                log_time: m.log_time,
                publish_time: m.publish_time,
            };
            w.write_to_known_channel(&header, &m.data)?;
            Ok(())
        })();
        failed = written.err();
    })
    .map_err(|why| anyhow::anyhow!("not a readable MCAP file: {why}"))?;
    if let Some(e) = failed {
        return Err(e.context(format!("{}: cannot write", tmp.display())));
    }
    w.finish()
        .with_context(|| format!("{}: cannot write", tmp.display()))?;
    Ok((messages, channels.len(), cut))
}
