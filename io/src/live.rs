//! The live view: the recorded topics served over the Foxglove WebSocket
//! protocol (the `foxglove` crate's server, subprotocol `foxglove.sdk.v1`)
//! while a run goes, with the protobuf schemas of the MCAP, so that Foxglove
//! shows the same panels live as afterwards from the file.
//!
//! It is fed by the recorder's thread, never by the loop: each record the
//! thread drains is offered, and one is sent every `1 / rate_hz` seconds of
//! the wall clock on average (the viewer's rate, whatever the loop's speed). The
//! server drops what a slow viewer cannot take; a viewer that connects,
//! leaves or stalls changes nothing upstream.

use std::sync::Arc;
use std::time::{Duration, Instant};

use foxglove::{ChannelBuilder, Context, PartialMetadata, RawChannel, Schema, WebSocketServer};

use crate::record::{
    encode_protobuf, CycleRecord, ProtoScratch, MAX_TAKE_UPS, PROTO_NAMES, TOPICS,
};

/// Why the live view could not start.
#[derive(Debug, thiserror::Error)]
#[error("live view on {listen}: {why}")]
pub struct LiveError {
    /// The address asked for.
    pub listen: String,
    /// What the server said.
    pub why: String,
}

/// Where and how fast to serve.
#[derive(Debug, Clone, PartialEq)]
pub struct LiveOptions {
    /// `host:port` to listen on.
    pub listen: String,
    /// Messages per topic per second sent to viewers.
    pub rate_hz: f64,
}

/// A running live view.
pub struct Live {
    channels: Vec<Arc<RawChannel>>,
    every: Duration,
    /// When the next record is due: a schedule, so that a thread that drains
    /// in batches still sends `rate_hz` on average.
    next: Option<Instant>,
    sent: u64,
    server: Option<foxglove::WebSocketServerHandle>,
    _context: Arc<Context>,
}

impl Live {
    /// Starts the server on `options.listen`, advertising every topic.
    pub fn start(options: &LiveOptions, run: &str) -> Result<Live, LiveError> {
        let fail = |why: String| LiveError {
            listen: options.listen.clone(),
            why,
        };
        let (host, port) = options
            .listen
            .rsplit_once(':')
            .ok_or_else(|| fail("write it as host:port".into()))?;
        let port: u16 = port
            .parse()
            .map_err(|_| fail(format!("`{port}` is not a port")))?;
        let context = Context::new();
        let mut channels = Vec::with_capacity(TOPICS.len());
        for (topic, name) in TOPICS.iter().zip(PROTO_NAMES) {
            let ch = ChannelBuilder::new(*topic)
                .message_encoding("protobuf")
                .schema(Schema::new(
                    name,
                    "protobuf",
                    crate::proto::FILE_DESCRIPTOR_SET,
                ))
                .add_metadata("run", run)
                .context(&context)
                .build_raw()
                .map_err(|e| fail(e.to_string()))?;
            channels.push(ch);
        }
        let (name, host, ctx) = (format!("skyloop {run}"), host.to_string(), context.clone());
        // Started from a thread of normal policy on any CPU, so that the server's
        // runtime threads do not inherit a real-time node's priority and CPU.
        let server = std::thread::spawn(move || {
            crate::record::leave_real_time();
            WebSocketServer::new()
                .name(name)
                .bind(host, port)
                .context(&ctx)
                .start_blocking()
        })
        .join()
        .map_err(|_| fail("the server's thread panicked".into()))?
        .map_err(|e| fail(e.to_string()))?;
        Ok(Live {
            channels,
            every: Duration::from_secs_f64(1.0 / options.rate_hz),
            next: None,
            sent: 0,
            server: Some(server),
            _context: context,
        })
    }

    /// The port it listens on.
    pub fn port(&self) -> u16 {
        self.server.as_ref().map_or(0, |s| s.port())
    }

    /// Records sent so far.
    pub fn sent(&self) -> u64 {
        self.sent
    }

    /// Offers a record drained by the recorder: sent when its turn has come.
    pub fn offer(&mut self, r: &CycleRecord, buf: &mut Vec<u8>, scratch: &mut ProtoScratch) {
        let now = Instant::now();
        match self.next {
            Some(due) if now < due => return,
            // More than a period behind (a stalled writer): start the schedule again from now.
            Some(due) if now < due + self.every => self.next = Some(due + self.every),
            _ => self.next = Some(now + self.every),
        }
        self.sent += 1;
        let log_time = PartialMetadata {
            log_time: Some((r.state.time_s * 1e9).round() as u64),
        };
        for (topic, ch) in self.channels.iter().enumerate() {
            if !ch.has_sinks() {
                continue;
            }
            let take_ups = if topic == 4 {
                (r.take_ups_len as usize).min(MAX_TAKE_UPS)
            } else {
                1
            };
            for k in 0..take_ups {
                if encode_protobuf(buf, scratch, r, topic, (topic == 4).then(|| &r.take_ups[k]))
                    .is_ok()
                {
                    ch.log_with_meta(buf, log_time);
                }
            }
        }
    }
}

impl Drop for Live {
    fn drop(&mut self) {
        if let Some(s) = self.server.take() {
            s.stop().wait_blocking();
        }
    }
}
