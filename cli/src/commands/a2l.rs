//! `skyloop a2l`: the A2L of a schedule's XCP slave.

use std::path::PathBuf;

use anyhow::Result;
use clap::Args;
use skyloop_schedule::{Override, Schedule};

/// Arguments of `skyloop a2l`.
#[derive(Debug, Args)]
pub struct A2lArgs {
    /// The schedule whose run the slave serves (its law says which tunables are writable).
    pub schedule: PathBuf,
    /// The A2L to write.
    #[arg(long, value_name = "FILE.a2l")]
    pub out: PathBuf,
    /// Where the slave listens, for the A2L's XCP_ON_UDP_IP (default: the schedule's
    /// `xcp.listen`, else 127.0.0.1:5555).
    #[arg(long, value_name = "HOST:PORT")]
    pub listen: Option<String>,
    /// Set any schedule key, as `skyloop run --set` does (e.g. `controller.law=constant`).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<Override>,
}

/// Runs the command.
pub fn run(args: &A2lArgs) -> Result<()> {
    let schedule = Schedule::resolve(&args.schedule, &args.set, None)?.schedule;
    let listen = args
        .listen
        .clone()
        .or_else(|| schedule.xcp.as_ref().map(|x| x.listen.clone()))
        .unwrap_or_else(|| "127.0.0.1:5555".into());
    // The A2L's XCP_ON_UDP_IP block takes an address and a port, nothing else.
    if listen.parse::<std::net::SocketAddr>().is_err() {
        anyhow::bail!(
            "--listen: `{}` is not an IP address and port (HOST:PORT, e.g. 127.0.0.1:5555)",
            listen.escape_debug()
        );
    }
    let text = skyloop_runtime::a2l::of_schedule(&schedule, &listen).map_err(anyhow::Error::msg)?;
    skyloop_core::files::write_new(&args.out, text.as_bytes()).map_err(anyhow::Error::msg)?;
    eprintln!("a2l: wrote {} (XCP on UDP {listen})", args.out.display());
    Ok(())
}
