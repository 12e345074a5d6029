//! `skyloop mcap-recover`: makes a killed run's recording whole again.
//!
//! The recorder closes a chunk at least every second, so a run that is killed
//! (SIGKILL, power loss) leaves every chunk but the last readable; what it cannot
//! leave is the summary and the footer that indexed readers (the Python `mcap`
//! reader's `make_reader`, Foxglove) start from. A streaming read recovers every
//! message up to the cut; this command writes them again, schemas and channels
//! included, into a complete, indexed file.

use std::collections::HashMap;
use std::path::PathBuf;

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

/// Runs the command.
pub fn run(args: &RecoverArgs) -> Result<()> {
    let bytes = std::fs::read(&args.file).with_context(|| format!("{}: cannot read", args.file.display()))?;
    let out = args.out.clone().unwrap_or_else(|| args.file.with_extension("recovered.mcap"));
    if out == args.file {
        bail!("--out {}: write the recovered file beside the damaged one, not over it", out.display());
    }
    let file = std::fs::File::create(&out).with_context(|| format!("{}: cannot create", out.display()))?;
    let mut w = mcap::WriteOptions::new()
        .compression(Some(mcap::Compression::Zstd))
        .profile("")
        .create(std::io::BufWriter::new(file))
        .with_context(|| format!("{}: cannot write", out.display()))?;
    let mut channels: HashMap<u16, u16> = HashMap::new();
    let (mut messages, mut cut) = (0u64, None);
    for m in mcap::MessageStream::new(&bytes).with_context(|| format!("{}: not an MCAP file", args.file.display()))? {
        let m = match m {
            Ok(m) => m,
            Err(e) => {
                // The cut: everything before it is kept.
                cut = Some(e.to_string());
                break;
            }
        };
        let id = match channels.get(&m.channel.id) {
            Some(id) => *id,
            None => {
                let schema = match &m.channel.schema {
                    Some(s) => w.add_schema(&s.name, &s.encoding, &s.data)?,
                    None => 0,
                };
                let id = w.add_channel(schema, &m.channel.topic, &m.channel.message_encoding, &m.channel.metadata)?;
                channels.insert(m.channel.id, id);
                id
            }
        };
        let header = mcap::records::MessageHeader { channel_id: id, sequence: m.sequence, log_time: m.log_time, publish_time: m.publish_time };
        w.write_to_known_channel(&header, &m.data)?;
        messages += 1;
    }
    w.finish().with_context(|| format!("{}: cannot write", out.display()))?;
    match cut {
        Some(why) => eprintln!("mcap-recover: {} messages on {} channels kept; the file was cut there ({why})", messages, channels.len()),
        None => eprintln!("mcap-recover: {} messages on {} channels; the file was whole", messages, channels.len()),
    }
    eprintln!("mcap-recover: wrote {}", out.display());
    Ok(())
}
