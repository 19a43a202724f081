//! A statistics table's counts (`team × nodes` of them, robot-major) in frames that fit the
//! links' slots at any team size: the agent sends them as chunks of [`chunk_len`] entries,
//! the world (and, forwarded, the coordinator) puts them back together with a
//! [`TableAssembly`]. One table of 256 agents on a 163-node map is 41 728 counts; a slot of
//! the agents' `up` link holds one reply (a telemetry blob and two envelopes), so a chunk is
//! bounded by the telemetry bound (at most 5 bytes per count as a varint).

use crate::frames::telemetry_bound;

/// Counts per chunk for a graph of `nodes` nodes: fits any slot sized for a reply.
pub fn chunk_len(nodes: usize) -> usize {
    (telemetry_bound(nodes, 0) / 5).max(64)
}

/// Counts per chunk on the world's report link to the coordinator, whose slots hold a step
/// record of every agent's telemetry: a whole table of `agents` rows in one frame, so the
/// forwarded tables cost one slot each of the report buffer.
pub fn report_chunk_len(agents: usize, nodes: usize) -> usize {
    (agents * (telemetry_bound(nodes, 0) + 64) / 5).max(chunk_len(nodes))
}

/// `counts` as (offset, chunk) pairs of at most `len` counts each (one empty chunk for an
/// empty table, so the receiver still learns its size).
pub fn chunks(counts: &[u32], len: usize) -> Vec<(u32, &[u32])> {
    if counts.is_empty() {
        return vec![(0, counts)];
    }
    counts
        .chunks(len.max(1))
        .enumerate()
        .map(|(i, c)| ((i * len.max(1)) as u32, c))
        .collect()
}

/// A table being put back together from its chunks (any order; a repeated chunk is harmless).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct TableAssembly {
    /// The table's size, from its first chunk.
    total: Option<usize>,
    counts: Vec<u32>,
    have: Vec<bool>,
    filled: usize,
}

impl TableAssembly {
    /// Adds one chunk of a table of `total` counts; a chunk that does not fit the table (or
    /// a `total` that changed) is refused (false).
    pub fn add(&mut self, offset: u32, total: u32, part: &[u32]) -> bool {
        let (offset, total) = (offset as usize, total as usize);
        match self.total {
            None => {
                self.total = Some(total);
                self.counts = vec![0; total];
                self.have = vec![false; total];
            }
            Some(t) if t != total => return false,
            Some(_) => {}
        }
        if offset.saturating_add(part.len()) > total {
            return false;
        }
        for (i, &c) in part.iter().enumerate() {
            let k = offset + i;
            if !self.have[k] {
                self.have[k] = true;
                self.filled += 1;
            }
            self.counts[k] = c;
        }
        true
    }

    /// The whole table, once every count arrived.
    pub fn complete(&self) -> Option<&[u32]> {
        (self.total.is_some() && self.filled == self.counts.len()).then_some(&self.counts)
    }

    /// Takes the whole table (and starts over), if complete.
    pub fn take(&mut self) -> Option<Vec<u32>> {
        self.complete()?;
        let t = std::mem::take(&mut self.counts);
        *self = TableAssembly::default();
        Some(t)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_table_survives_chunking_in_any_order_with_repeats() {
        let table: Vec<u32> = (0..1000).map(|i| i * 7 % 13).collect();
        let mut parts = chunks(&table, 64);
        assert_eq!(parts.len(), 16);
        parts.reverse();
        let mut a = TableAssembly::default();
        for (i, (off, c)) in parts.iter().enumerate() {
            assert!(a.add(*off, 1000, c));
            if i == 3 {
                assert!(a.add(*off, 1000, c), "a repeat is harmless");
            }
            assert_eq!(a.complete().is_some(), i + 1 == parts.len());
        }
        assert_eq!(a.take(), Some(table));
        assert_eq!(a, TableAssembly::default());
        assert!(
            !a.add(990, 1000, &[1; 20]),
            "a chunk past the end is refused"
        );
    }

    #[test]
    fn an_empty_table_is_one_empty_chunk() {
        let parts = chunks(&[], 64);
        let mut a = TableAssembly::default();
        assert!(a.complete().is_none());
        assert!(a.add(parts[0].0, 0, parts[0].1));
        assert_eq!(a.take(), Some(Vec::new()));
    }

    /// The worst chunk (every count a 5-byte varint) fits the `up` link's slots at any team.
    #[cfg(feature = "ipc")]
    #[test]
    fn the_largest_chunk_frame_fits_the_up_link() {
        use crate::frames::{FromAgent, encode_frame};
        use crate::transport::iox::SwarmQos;
        for nodes in [1, 14, 40, 163, 1000] {
            for agents in [1, 8, 256, 1024] {
                let frame = FromAgent::Table {
                    agent: u16::MAX,
                    census_step: Some(u64::MAX),
                    offset: u32::MAX,
                    total: u32::MAX,
                    counts: vec![u32::MAX; chunk_len(nodes)],
                };
                let mut buf = Vec::new();
                encode_frame(u64::MAX, &frame, &mut buf).unwrap();
                let slot = SwarmQos::for_swarm(agents, nodes, 128).up.max_frame;
                assert!(
                    buf.len() <= slot,
                    "{nodes} nodes, {agents}: {} > {slot}",
                    buf.len()
                );
            }
        }
    }
}
