//! A live Foxglove WebSocket server (feature `live`): the Foxglove app connects to
//! `ws://127.0.0.1:PORT` and sees the run as it happens, on the same channels, schemas and
//! message bytes as a recording of it ([`crate::sink`] says why they cannot differ).
//!
//! Owns the server (the `foxglove` crate's, on its own tokio runtime), the [`FoxgloveSink`]
//! that a [`crate::Recorder`] writes into, and the *latch*: the last message of every
//! channel, sent to a client when it subscribes. Why: the map, the graph and the scene are
//! written once at step 0, and a person opens the app after the run started; without the
//! latch their panels would stay empty. With it, a late client (even one that connects after
//! the run ended, while the command holds the server open) sees the latest state at once.
//!
//! A slow client never slows the run: the server queues at most
//! [`LiveServer::BACKLOG`] messages per client and drops the oldest beyond it, and the
//! recorder's own queue in front of the server drops whole frames when full (the observer
//! uses [`crate::ThreadedRecorder::try_step`]).
//!
//! Clients connect to the [`crate::subprotocol_front`], which passes them to the crate's
//! server on a private loopback port: that is how clients offering the protocol's first
//! name, `foxglove.websocket.v1` (the npm `@foxglove/ws-protocol` client), are served too.

use std::sync::{Arc, Mutex, MutexGuard, PoisonError};

use foxglove::websocket::{ChannelView, Client, ServerListener};
use foxglove::{Context, PartialMetadata, RawChannel, Schema, WebSocketServerHandle};

use crate::error::RecordError;
use crate::sink::{MessageMeta, MessageSink};
use crate::subprotocol_front::Front;

/// One channel of the server and its last message (log time, bytes).
struct Latched {
    channel: Arc<RawChannel>,
    last: Option<(u64, Vec<u8>)>,
}

/// Every channel the sink made, by the sink's channel id.
#[derive(Default)]
struct Latch {
    channels: Mutex<Vec<Latched>>,
}

impl Latch {
    fn lock(&self) -> MutexGuard<'_, Vec<Latched>> {
        // A panic elsewhere leaves the list as it was: still whole, still usable.
        self.channels.lock().unwrap_or_else(PoisonError::into_inner)
    }
}

/// Sends a subscribing client the channel's last message (module docs). Under the latch's
/// lock, so it cannot overtake a newer message the sink is putting at the same moment.
struct LatchListener(Arc<Latch>);

impl ServerListener for LatchListener {
    fn on_subscribe(&self, client: Client, channel: ChannelView) {
        let Some(sink) = client.sink_id() else {
            return;
        };
        let channels = self.0.lock();
        let found = channels.iter().find(|l| l.channel.id() == channel.id());
        if let Some(Latched {
            channel,
            last: Some((log_time, bytes)),
        }) = found
        {
            let meta = PartialMetadata {
                log_time: Some(*log_time),
            };
            channel.log_with_meta_to_sink(bytes, meta, Some(sink));
        }
    }
}

/// The server (module docs). Dropping it stops serving.
pub struct LiveServer {
    context: Arc<Context>,
    latch: Arc<Latch>,
    handle: Option<WebSocketServerHandle>,
    front: Option<Front>,
    port: u16,
}

impl LiveServer {
    /// Messages queued per client before the oldest are dropped: about two seconds of a
    /// default swarm (8 robots, 4 estimators) at 20 steps per second.
    pub const BACKLOG: usize = 4096;

    /// Serves on 127.0.0.1:`port` (0: any free port); `name` is what the app shows.
    pub fn start(port: u16, name: &str) -> Result<LiveServer, RecordError> {
        let context = Context::new();
        let latch = Arc::new(Latch::default());
        let handle = context
            .websocket_server()
            .name(name)
            .bind("127.0.0.1", 0)
            .message_backlog_size(Self::BACKLOG)
            .listener(Arc::new(LatchListener(Arc::clone(&latch))))
            .start_blocking()
            .map_err(|e| RecordError::Live(format!("serving on 127.0.0.1: {e}")))?;
        let front = match Front::start(port, handle.port()) {
            Ok(f) => f,
            Err(e) => {
                handle.stop().detach_all();
                return Err(RecordError::Live(format!(
                    "serving on 127.0.0.1:{port}: {e}"
                )));
            }
        };
        Ok(LiveServer {
            context,
            latch,
            handle: Some(handle),
            port: front.port(),
            front: Some(front),
        })
    }

    pub fn port(&self) -> u16 {
        self.port
    }

    /// What to open in the Foxglove app (Open connection → Foxglove WebSocket).
    pub fn url(&self) -> String {
        format!("ws://127.0.0.1:{}", self.port)
    }

    pub fn client_count(&self) -> usize {
        self.handle
            .as_ref()
            .map_or(0, WebSocketServerHandle::client_count)
    }

    /// A sink whose channels and messages this server publishes. One per run: its channel
    /// ids are its own.
    pub fn sink(&self) -> FoxgloveSink {
        FoxgloveSink {
            context: Arc::clone(&self.context),
            latch: Arc::clone(&self.latch),
            schemas: Vec::new(),
        }
    }
}

impl std::fmt::Debug for LiveServer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LiveServer")
            .field("port", &self.port)
            .finish_non_exhaustive()
    }
}

impl Drop for LiveServer {
    fn drop(&mut self) {
        // No new client first; the open ones end as the server closes them.
        drop(self.front.take());
        if let Some(h) = self.handle.take() {
            // Clients are told the server is going; its tasks end on their own runtime.
            h.stop().detach_all();
        }
    }
}

/// The [`MessageSink`] of a [`LiveServer`].
pub struct FoxgloveSink {
    context: Arc<Context>,
    latch: Arc<Latch>,
    /// By schema id − 1.
    schemas: Vec<Schema>,
}

impl MessageSink for FoxgloveSink {
    type Output = ();

    fn add_schema(&mut self, name: &str, encoding: &str, data: &[u8]) -> Result<u16, RecordError> {
        self.schemas.push(Schema::new(
            name.to_string(),
            encoding.to_string(),
            data.to_vec(),
        ));
        u16::try_from(self.schemas.len()).map_err(|_| RecordError::Live("too many schemas".into()))
    }

    fn add_channel(
        &mut self,
        schema: u16,
        topic: &str,
        message_encoding: &str,
    ) -> Result<u16, RecordError> {
        let schema = usize::from(schema)
            .checked_sub(1)
            .and_then(|i| self.schemas.get(i).cloned());
        let channel = self
            .context
            .channel_builder(topic)
            .message_encoding(message_encoding)
            .schema(schema)
            .build_raw()
            .map_err(|e| RecordError::Live(format!("channel {topic}: {e}")))?;
        let mut channels = self.latch.lock();
        let id = u16::try_from(channels.len())
            .map_err(|_| RecordError::Live("too many channels".into()))?;
        channels.push(Latched {
            channel,
            last: None,
        });
        Ok(id)
    }

    /// Foxglove's WebSocket protocol has no metadata records: a live client reads the same
    /// facts from the scene's channel.
    fn metadata(
        &mut self,
        _name: &str,
        _entries: &std::collections::BTreeMap<String, String>,
    ) -> Result<(), RecordError> {
        Ok(())
    }

    fn message(&mut self, meta: &MessageMeta, data: &[u8]) -> Result<(), RecordError> {
        let mut channels = self.latch.lock();
        let latched = channels
            .get_mut(usize::from(meta.channel))
            .ok_or_else(|| RecordError::Live(format!("no channel {}", meta.channel)))?;
        let opts = PartialMetadata {
            log_time: Some(meta.log_time),
        };
        latched.channel.log_with_meta(data, opts);
        let last = latched.last.get_or_insert_with(|| (0, Vec::new()));
        last.0 = meta.log_time;
        last.1.clear();
        last.1.extend_from_slice(data);
        Ok(())
    }

    /// The channels stay advertised with their last messages, for clients that connect
    /// while the command holds the server open after the run.
    fn finish(self) -> Result<(), RecordError> {
        Ok(())
    }
}
