//! A recording read with the `mcap` crate, raw, as a Foxglove client's messages are compared
//! with it (tests foxglove_live and foxglove_ws_protocol).

#![allow(dead_code)]

use std::collections::BTreeMap;
use std::path::Path;

/// (topic, log time) → the messages with that time, in file order.
pub type Messages = BTreeMap<(String, u64), Vec<Vec<u8>>>;

pub struct Recorded {
    /// Topic → (message encoding, schema name or "", schema bytes).
    pub channels: BTreeMap<String, (String, String, Vec<u8>)>,
    pub messages: Messages,
    /// Topic → its last message.
    pub last: BTreeMap<String, (u64, Vec<u8>)>,
}

pub fn read_mcap(path: &Path) -> Recorded {
    let bytes = std::fs::read(path).expect("the recording");
    let mut rec = Recorded {
        channels: BTreeMap::new(),
        messages: BTreeMap::new(),
        last: BTreeMap::new(),
    };
    for m in mcap::MessageStream::new(&bytes).expect("mcap") {
        let m = m.expect("message");
        let topic = m.channel.topic.clone();
        let schema = m.channel.schema.as_ref();
        rec.channels.entry(topic.clone()).or_insert_with(|| {
            (
                m.channel.message_encoding.clone(),
                schema.map_or_else(String::new, |s| s.name.clone()),
                schema.map_or_else(Vec::new, |s| s.data.to_vec()),
            )
        });
        let data = m.data.to_vec();
        rec.last.insert(topic.clone(), (m.log_time, data.clone()));
        rec.messages
            .entry((topic, m.log_time))
            .or_default()
            .push(data);
    }
    rec
}

/// Topic → the last message among `got` (topic, log time, payload), by log time.
pub fn last_of(got: &[(String, u64, Vec<u8>)]) -> BTreeMap<String, (u64, Vec<u8>)> {
    let mut last = BTreeMap::new();
    for (topic, t, data) in got {
        let newer = last
            .get(topic)
            .is_none_or(|(lt, _): &(u64, Vec<u8>)| *t >= *lt);
        if newer {
            last.insert(topic.clone(), (*t, data.clone()));
        }
    }
    last
}
