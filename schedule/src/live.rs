//! The `[live]` table: the run's topics served live to Foxglove
//! (`skyloop_io::live`), or `skyloop run --live HOST:PORT`.
//!
//! ```toml
//! [live]
//! listen = "127.0.0.1:8765"   # where the Foxglove WebSocket server listens
//! rate_hz = 50                # messages per topic per second to viewers (0.1 to 1000)
//! ```
//!
//! It is fed from the recorder's queue, so the recording must be on.

use serde::{Deserialize, Serialize};
use skyloop_core::params::{Checker, ParamError};
use skyloop_io::live::LiveOptions;

/// The default rate to viewers: what a person follows, at little cost.
pub const DEFAULT_RATE_HZ: f64 = 50.0;

/// The `[live]` table.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RawLive {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    listen: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    rate_hz: Option<f64>,
}

impl RawLive {
    /// The live view asked for, if one is: `recording` says whether the recorder runs.
    pub fn check(
        &self,
        c: &Checker<'_>,
        recording: bool,
    ) -> Result<Option<LiveOptions>, ParamError> {
        let rate_hz = c.within(
            "rate_hz",
            self.rate_hz.unwrap_or(DEFAULT_RATE_HZ),
            0.1,
            1000.0,
        )?;
        let Some(listen) = &self.listen else {
            return match self.rate_hz {
                Some(_) => Err(c.error(
                    "rate_hz",
                    "is for a live view: give listen = \"HOST:PORT\" too",
                )),
                None => Ok(None),
            };
        };
        let port = listen
            .rsplit_once(':')
            .and_then(|(host, port)| (!host.is_empty()).then_some(port))
            .and_then(|p| p.parse::<u16>().ok());
        if port.is_none() {
            return Err(c.error(
                "listen",
                format!(
                    "`{}`: write HOST:PORT, such as 127.0.0.1:8765",
                    skyloop_core::params::echo(listen)
                ),
            ));
        }
        if !recording {
            return Err(c.error("listen", "the live view is fed from the recorder's queue: record.mode must be full or preview"));
        }
        Ok(Some(LiveOptions {
            listen: listen.clone(),
            rate_hz,
        }))
    }
}
