//! The `[xcp]` table: the run's XCP slave (`skyloop_io::xcp`), or `skyloop
//! run --xcp HOST:PORT`.
//!
//! ```toml
//! [xcp]
//! listen = "127.0.0.1:5555"   # UDP; port 0 picks a free one (the summary says which)
//! ```
//!
//! Its measurements are fed from the recorder's queue, so the recording must
//! be on and keep every cycle (`record.every_cycles = 1`).

use serde::{Deserialize, Serialize};
use skyloop_core::params::{Checker, ParamError};
use skyloop_io::xcp::XcpOptions;

/// The `[xcp]` table.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawXcp {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    listen: Option<String>,
}

impl RawXcp {
    /// The slave asked for, if one is: `recording` says whether the recorder
    /// runs, `every_cycles` how many cycles it keeps one of.
    pub fn check(
        &self,
        c: &Checker<'_>,
        recording: bool,
        every_cycles: u32,
    ) -> Result<Option<XcpOptions>, ParamError> {
        let Some(listen) = &self.listen else {
            return Ok(None);
        };
        let ok = listen
            .rsplit_once(':')
            .is_some_and(|(host, port)| !host.is_empty() && port.parse::<u16>().is_ok());
        if !ok {
            return Err(c.error(
                "listen",
                format!(
                    "`{}`: write HOST:PORT, such as 127.0.0.1:5555",
                    skyloop_core::params::echo(listen)
                ),
            ));
        }
        if !recording {
            return Err(c.error("listen", "the XCP slave is fed from the recorder's queue: record.mode must be full or preview"));
        }
        if every_cycles != 1 {
            return Err(c.error("listen", format!("the XCP slave measures every cycle: record.every_cycles is {every_cycles}, it must be 1")));
        }
        Ok(Some(XcpOptions {
            listen: listen.clone(),
        }))
    }
}
