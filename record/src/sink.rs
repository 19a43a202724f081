//! Where a recorder's encoded messages go: an MCAP file ([`McapSink`]) or, with the `live`
//! feature, a Foxglove WebSocket server (`crate::foxglove_live`).
//!
//! Why a trait: which topics a frame becomes, and how each message is encoded, is decided
//! once, in [`crate::mcap_writer::Recorder`]. A file and a live server differ only in what
//! registering a schema or a channel and putting a message mean, so a Foxglove user watching
//! a run live sees exactly the channels, schemas and bytes a recording of it holds.

use std::collections::BTreeMap;
use std::io::{Seek, Write};

use crate::compression::ChunkCompression;
use crate::error::RecordError;

/// One message's header: its channel (an id the sink gave), its place and its time.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MessageMeta {
    pub channel: u16,
    pub sequence: u32,
    /// Nanoseconds: step × the scene's step period after the scene's time origin.
    pub log_time: u64,
}

/// A destination of encoded messages (module docs).
pub trait MessageSink {
    /// What finishing gives back (the written output, or nothing).
    type Output;

    /// Registers a schema; its id for [`MessageSink::add_channel`] (never 0: 0 is "none").
    fn add_schema(&mut self, name: &str, encoding: &str, data: &[u8]) -> Result<u16, RecordError>;

    /// Registers a topic with its schema (0: none) and message encoding; its channel id.
    fn add_channel(
        &mut self,
        schema: u16,
        topic: &str,
        message_encoding: &str,
    ) -> Result<u16, RecordError>;

    /// Puts a metadata record (`name`: key → value).
    fn metadata(
        &mut self,
        name: &str,
        entries: &BTreeMap<String, String>,
    ) -> Result<(), RecordError>;

    /// Puts one encoded message.
    fn message(&mut self, meta: &MessageMeta, data: &[u8]) -> Result<(), RecordError>;

    /// Ends the output.
    fn finish(self) -> Result<Self::Output, RecordError>;
}

/// An MCAP file (or any seekable output) written with the `mcap` crate.
pub struct McapSink<W: Write + Seek> {
    writer: mcap::Writer<W>,
}

impl<W: Write + Seek> McapSink<W> {
    /// A writer whose chunks are compressed with `compression`. Chunk CRCs stay on: a reader
    /// can tell a damaged chunk (they cost about 3 % of the writer's instructions).
    pub fn new(out: W, compression: ChunkCompression) -> Result<Self, RecordError> {
        let options = mcap::WriteOptions::new()
            .compression(compression.mcap())
            .compression_level(compression.level())
            // Compression on the writer thread itself: the machine this runs on has the
            // run's thread, and at most one core for the writer.
            .compression_threads(0)
            .profile("")
            // What tells a recording of ours from another file (`mcap_file::check_replaceable`).
            .library(concat!("swarmrank-record ", env!("CARGO_PKG_VERSION")));
        Ok(McapSink {
            writer: options.create(out)?,
        })
    }
}

impl<W: Write + Seek> MessageSink for McapSink<W> {
    type Output = W;

    fn add_schema(&mut self, name: &str, encoding: &str, data: &[u8]) -> Result<u16, RecordError> {
        Ok(self.writer.add_schema(name, encoding, data)?)
    }

    fn add_channel(
        &mut self,
        schema: u16,
        topic: &str,
        message_encoding: &str,
    ) -> Result<u16, RecordError> {
        Ok(self
            .writer
            .add_channel(schema, topic, message_encoding, &BTreeMap::new())?)
    }

    fn metadata(
        &mut self,
        name: &str,
        entries: &BTreeMap<String, String>,
    ) -> Result<(), RecordError> {
        let record = mcap::records::Metadata {
            name: name.to_string(),
            metadata: entries.clone(),
        };
        Ok(self.writer.write_metadata(&record)?)
    }

    fn message(&mut self, meta: &MessageMeta, data: &[u8]) -> Result<(), RecordError> {
        let header = mcap::records::MessageHeader {
            channel_id: meta.channel,
            sequence: meta.sequence,
            log_time: meta.log_time,
            publish_time: meta.log_time,
        };
        self.writer.write_to_known_channel(&header, data)?;
        Ok(())
    }

    fn finish(mut self) -> Result<W, RecordError> {
        self.writer.finish()?;
        let mut out = self.writer.into_inner();
        out.flush().map_err(RecordError::Write)?;
        Ok(out)
    }
}
