//! `skyloop candump`: a run's CAN frames as a can-utils log.
//!
//! Reads `RUN/run.mcap`'s `/can/frames` (every frame the plant sent and
//! received, raw) and writes them in file order as `candump -L` lines, which
//! `canplayer` replays onto a bus and `cansniffer`, Wireshark and python-can
//! read: `(SECONDS.MICROSECONDS) IFACE ID#HEXDATA` for classic CAN,
//! `ID##1HEXDATA` for CAN FD, stamped with each frame's wall time.

use std::io::Write;
use std::path::{Path, PathBuf};

use anyhow::{anyhow, bail, Result};
use clap::Args;
use skyloop_io::can::candump;
use skyloop_io::mcap_read::{for_each_message, has_topic, read_recording};
use skyloop_io::record::{topic, CanFrameMsg, CanFrameRecord};

/// Arguments of `skyloop candump`.
#[derive(Debug, Args)]
pub struct CandumpArgs {
    /// The run's folder (the `--out` of `skyloop run`), which holds `run.mcap`.
    pub run: PathBuf,
    /// Where to write the log (default: standard output).
    #[arg(long, value_name = "FILE")]
    pub out: Option<PathBuf>,
    /// The interface each line names (default: the run's `[run] can_iface`, else vcan0).
    #[arg(long, value_name = "NAME")]
    pub iface: Option<String>,
}

/// The interface the run used: `[run] can_iface` of its resolved schedule, else vcan0.
fn run_iface(run: &Path) -> String {
    let path = run.join(skyloop_schedule::RESOLVED_FILE);
    skyloop_core::params::read_bounded(&path, skyloop_core::params::MAX_FILE_BYTES, "a schedule")
        .ok()
        .and_then(|text| text.parse::<toml::Table>().ok())
        .and_then(|t| t.get("run")?.get("can_iface")?.as_str().map(str::to_string))
        .unwrap_or_else(|| "vcan0".into())
}

/// What a recording's `/can/frames` gave.
#[derive(Debug, Default, PartialEq)]
struct Dumped {
    /// Lines written.
    lines: u64,
    /// Messages of the channel seen.
    messages: u64,
    /// Frames whose id is not an 11-bit one, left out.
    not_standard: u64,
    /// Messages that hold no frame, left out, with the first one's reason.
    bad: u64,
    first_bad: Option<String>,
    /// Why the file stops short, where it does.
    cut: Option<String>,
}

/// Why a dump failed.
#[derive(Debug)]
enum DumpError {
    /// The recording could not be read at all.
    Read(String),
    /// The log could not be written.
    Write(std::io::Error),
}

/// Writes the `/can/frames` of the MCAP `bytes` to `out` as log lines on `iface`.
fn dump(bytes: &[u8], iface: &str, out: &mut impl Write) -> Result<Dumped, DumpError> {
    let mut d = Dumped::default();
    let mut line = String::with_capacity(256);
    let mut failed: Option<std::io::Error> = None;
    let (_, cut) = for_each_message(bytes, |m| {
        if m.channel.topic != topic::CAN_FRAMES || failed.is_some() {
            return;
        }
        d.messages += 1;
        let frame = serde_json::from_slice::<CanFrameMsg>(&m.data)
            .map_err(|e| e.to_string())
            .and_then(|msg| CanFrameRecord::from_msg(&msg));
        let f = match frame {
            Ok(f) => f,
            Err(why) => {
                d.bad += 1;
                d.first_bad
                    .get_or_insert_with(|| format!("message {}: {why}", m.sequence));
                return;
            }
        };
        line.clear();
        if !candump::write_line(&mut line, &f, iface) {
            d.not_standard += 1;
            return;
        }
        line.push('\n');
        match out.write_all(line.as_bytes()) {
            Ok(()) => d.lines += 1,
            Err(e) => failed = Some(e),
        }
    })
    .map_err(DumpError::Read)?;
    if let Some(e) = failed {
        return Err(DumpError::Write(e));
    }
    d.cut = cut;
    Ok(d)
}

/// Runs the command.
pub fn run(args: &CandumpArgs) -> Result<()> {
    let file = args.run.join("run.mcap");
    let bytes = read_recording(&file).map_err(|why| anyhow!(why))?;
    let iface = args.iface.clone().unwrap_or_else(|| run_iface(&args.run));
    // A named file is written whole or not at all, never through a link.
    let mut target = match &args.out {
        Some(path) => Some(skyloop_core::files::NewFile::create(path).map_err(anyhow::Error::msg)?),
        None => None,
    };
    let mut sink: Box<dyn Write + '_> = match target.as_mut() {
        Some(t) => Box::new(std::io::BufWriter::new(t.file())),
        None => Box::new(std::io::BufWriter::new(std::io::stdout().lock())),
    };
    let cannot_write = |e: std::io::Error| match &args.out {
        Some(path) => anyhow!("{}: cannot write: {e}", path.display()),
        None => anyhow!("standard output: cannot write: {e}"),
    };
    let d = dump(&bytes, &iface, &mut sink).map_err(|e| match e {
        DumpError::Read(why) => anyhow!("{}: {why}", file.display()),
        DumpError::Write(e) => cannot_write(e),
    })?;
    sink.flush().map_err(cannot_write)?;
    drop(sink);
    if d.messages == 0 && !has_topic(&bytes, topic::CAN_FRAMES) {
        // The unfinished file goes with `target`: nothing is left behind.
        match &d.cut {
            Some(why) => bail!(
                "{}: no {} channel in what can be read: the file stops short ({why})",
                file.display(),
                topic::CAN_FRAMES
            ),
            None => bail!(
                "{}: no {} channel: the run recorded no CAN frames (they are recorded with \
                 transport = \"can\" and recording on)",
                file.display(),
                topic::CAN_FRAMES
            ),
        }
    }
    if let Some(t) = target {
        t.finish().map_err(anyhow::Error::msg)?;
    }
    if d.not_standard > 0 {
        eprintln!(
            "candump: {} frames with an extended id left out (their id was not recorded)",
            d.not_standard
        );
    }
    if let Some(why) = &d.first_bad {
        eprintln!(
            "candump: {} messages of {} hold no frame, left out; the first: {why}",
            d.bad,
            topic::CAN_FRAMES
        );
    }
    if let Some(why) = &d.cut {
        eprintln!(
            "candump: {}: the file stops short, frames up to there kept: {why}",
            file.display()
        );
    }
    match &args.out {
        Some(path) => eprintln!(
            "candump: {} frames on {iface} written to {}",
            d.lines,
            path.display()
        ),
        None => eprintln!("candump: {} frames on {iface}", d.lines),
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use skyloop_io::record::{CycleRecord, FrameTap, RecordOptions, Recorder, Taps};

    fn temp_dir(tag: &str) -> PathBuf {
        let dir =
            std::env::temp_dir().join(format!("skyloop-candump-{tag}-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        dir
    }

    fn record(dir: &Path, frames: &[CanFrameRecord], tap: bool) {
        let can = tap.then(|| FrameTap::with_capacity(64));
        let rec = Recorder::start_with_taps(
            &dir.join("run.mcap"),
            16,
            "test",
            1_000_000,
            RecordOptions::default(),
            Taps {
                can: can.clone(),
                ..Taps::default()
            },
        )
        .unwrap();
        rec.push(CycleRecord::at(0, 0, 0));
        for f in frames {
            can.as_ref().unwrap().push(*f);
        }
        let (_, error) = rec.finish();
        assert!(error.is_none(), "{error:?}");
    }

    #[test]
    fn a_recording_dumps_as_candump_log_lines_in_file_order() {
        let dir = temp_dir("lines");
        let t = 1_436_509_052_249_713_000u64;
        let frames = [
            CanFrameRecord::new(0, t, 0x044, &[0x2A, 0x36, 0x6C, 0x2B, 0xBA], false, false),
            CanFrameRecord::new(0, t + 187_000, 0x123, &[0x11, 0x22, 0x33], true, true),
            CanFrameRecord::new(1, t + 1_000_000, u16::MAX, &[1], false, true),
            CanFrameRecord::new(1, t + 1_000_001, 0x7FF, &[], false, false),
        ];
        record(&dir, &frames, true);
        std::fs::write(
            dir.join(skyloop_schedule::RESOLVED_FILE),
            "[run]\nmode = \"realtime\"\ncan_iface = \"vcan7\"\n",
        )
        .unwrap();
        let out = dir.join("run.log");
        run(&CandumpArgs {
            run: dir.clone(),
            out: Some(out.clone()),
            iface: None,
        })
        .unwrap();
        assert_eq!(
            std::fs::read_to_string(&out).unwrap(),
            "(1436509052.249713) vcan7 044#2A366C2BBA\n\
             (1436509052.249900) vcan7 123##1112233\n\
             (1436509052.250713) vcan7 7FF#\n"
        );
        let bytes = std::fs::read(dir.join("run.mcap")).unwrap();
        let mut text = Vec::new();
        let d = dump(&bytes, "can0", &mut text).unwrap();
        assert_eq!((d.lines, d.messages, d.not_standard, d.bad), (3, 4, 1, 0));
        assert!(String::from_utf8(text)
            .unwrap()
            .starts_with("(1436509052.249713) can0 044#2A366C2BBA\n"));
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn a_recording_without_frames_is_an_error_that_names_the_file() {
        let dir = temp_dir("none");
        record(&dir, &[], false);
        let e = run(&CandumpArgs {
            run: dir.clone(),
            out: None,
            iface: None,
        })
        .unwrap_err()
        .to_string();
        assert!(
            e.contains("run.mcap") && e.contains("no /can/frames channel"),
            "{e}"
        );
        // An empty channel is a log of no lines.
        record(&dir, &[], true);
        let bytes = std::fs::read(dir.join("run.mcap")).unwrap();
        assert!(has_topic(&bytes, topic::CAN_FRAMES));
        std::fs::remove_dir_all(&dir).ok();
        let e = run(&CandumpArgs {
            run: dir.clone(),
            out: None,
            iface: None,
        })
        .unwrap_err()
        .to_string();
        assert!(e.contains("run.mcap") && e.contains("cannot read"), "{e}");
    }

    #[test]
    fn the_iface_defaults_to_vcan0_without_a_resolved_schedule() {
        let dir = temp_dir("iface");
        assert_eq!(run_iface(&dir), "vcan0");
        std::fs::remove_dir_all(&dir).ok();
    }
}
