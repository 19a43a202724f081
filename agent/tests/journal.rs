//! The measurement journal: round trip, recovery from a cut at every byte, detection of
//! flipped bytes, foreign files set aside (never replayed, never deleted), fsync policy
//! parsing, and replay into a fresh agent rebuilding its own row bit for bit.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicU32, Ordering};

use proptest::prelude::*;
use swarmrank_agent::estimate::{GbpParams, Schedule};
use swarmrank_agent::journal::{
    DamageKind, FsyncPolicy, HEADER_LEN, Journal, JournalRecord, encode_header, encode_record,
    scan, scan_file,
};
use swarmrank_agent::machine::{Agent, AgentParams};
use swarmrank_agent::map::embedded;
use swarmrank_agent::patrol::{PatrolContext, PatrolKind, PatrolParams};

/// A fresh directory under the system temp dir, removed on drop.
struct TempDir(PathBuf);

impl TempDir {
    fn new() -> TempDir {
        static N: AtomicU32 = AtomicU32::new(0);
        let p = std::env::temp_dir().join(format!(
            "swarmrank-journal-test-{}-{}",
            std::process::id(),
            N.fetch_add(1, Ordering::Relaxed)
        ));
        let _ = std::fs::remove_dir_all(&p);
        std::fs::create_dir_all(&p).expect("temp dir");
        TempDir(p)
    }
    fn file(&self, name: &str) -> PathBuf {
        self.0.join(name)
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

const RUN: u64 = 0xfeed_beef;

fn recs(n: usize) -> Vec<JournalRecord> {
    (0..n)
        .map(|i| JournalRecord {
            pose_var: 0.0,
            step: 1000 * i as u64 + 3,
            node: (7 * i as u32) % 300,
            value: 0.1 + i as f64 / 7.0,
        })
        .collect()
}

fn write_journal(path: &Path, agent: u16, records: &[JournalRecord]) {
    let (mut j, rec) = Journal::open(path, RUN, agent, FsyncPolicy::Always).unwrap();
    assert!(rec.created);
    for r in records {
        j.append(r).unwrap();
    }
}

/// File offsets where each record ends, computed from the format independently of the file.
fn boundaries(records: &[JournalRecord]) -> Vec<usize> {
    let mut at = HEADER_LEN;
    let mut v = vec![at];
    for r in records {
        let mut b = Vec::new();
        encode_record(r, &mut b);
        at += b.len();
        v.push(at);
    }
    v
}

#[test]
fn round_trip() {
    let dir = TempDir::new();
    let path = dir.file("agent-2.journal");
    let want = recs(5);
    write_journal(&path, 2, &want);
    let bytes = std::fs::read(&path).unwrap();
    assert_eq!(bytes.len(), *boundaries(&want).last().unwrap());
    let (j, rec) = Journal::open(&path, RUN, 2, FsyncPolicy::Never).unwrap();
    assert_eq!(rec.records, want);
    assert_eq!(
        (rec.truncated_bytes, rec.damage, rec.stale, rec.created),
        (0, None, None, false)
    );
    assert_eq!(j.path(), path);
    // The pure scanner reads the same file the same way.
    let (header, s) = scan_file(&bytes).unwrap();
    assert_eq!((header.run_id, header.agent), (RUN, 2));
    assert_eq!((s.records, s.good_len, s.damage), (want, bytes.len(), None));
}

#[test]
fn a_cut_at_every_byte_recovers_the_whole_records_before_it() {
    let dir = TempDir::new();
    let full = dir.file("full.journal");
    let want = recs(4);
    write_journal(&full, 1, &want);
    let bytes = std::fs::read(&full).unwrap();
    let ends = boundaries(&want);
    let more = [
        JournalRecord {
            pose_var: 0.0,
            step: 99_000,
            node: 1,
            value: -2.5,
        },
        JournalRecord {
            pose_var: 0.0,
            step: 99_001,
            node: 2,
            value: 3.25,
        },
    ];
    for cut in 0..=bytes.len() {
        let path = dir.file(&format!("cut-{cut}.journal"));
        std::fs::write(&path, &bytes[..cut]).unwrap();
        let (mut j, rec) = Journal::open(&path, RUN, 1, FsyncPolicy::Every(2)).unwrap();
        let kept = if cut < HEADER_LEN {
            // An empty file (crash before the header) is just started; a torn header is not a
            // journal this code trusts: set aside, started afresh.
            assert!(rec.created, "cut {cut}");
            assert_eq!(rec.stale.is_some(), cut > 0, "cut {cut}");
            if let Some(stale) = &rec.stale {
                assert_eq!(std::fs::read(stale).unwrap(), &bytes[..cut]);
            }
            0
        } else {
            let whole = ends.iter().filter(|&&e| e <= cut).count() - 1;
            let good = ends[whole];
            assert_eq!(rec.records, want[..whole], "cut {cut}");
            assert_eq!(rec.truncated_bytes, (cut - good) as u64, "cut {cut}");
            assert_eq!(rec.damage.is_some(), cut != good, "cut {cut}");
            if let Some(d) = &rec.damage {
                assert_eq!(d.offset, good, "cut {cut}");
                assert!(matches!(d.kind, DamageKind::Torn { .. }), "cut {cut}: {d}");
            }
            assert_eq!(std::fs::metadata(&path).unwrap().len(), good as u64);
            whole
        };
        for r in &more {
            j.append(r).unwrap();
        }
        drop(j);
        let (_, again) = Journal::open(&path, RUN, 1, FsyncPolicy::Never).unwrap();
        let mut expect = want[..kept].to_vec();
        expect.extend_from_slice(&more);
        assert_eq!(again.records, expect, "cut {cut}");
        assert_eq!(
            (again.truncated_bytes, again.damage),
            (0, None),
            "cut {cut}"
        );
    }
}

#[test]
fn a_flipped_byte_is_detected_and_the_records_before_it_kept() {
    let dir = TempDir::new();
    let clean = dir.file("clean.journal");
    let want = recs(4);
    write_journal(&clean, 0, &want);
    let bytes = std::fs::read(&clean).unwrap();
    let ends = boundaries(&want);
    // Every byte of the third record: length (2), checksum (4), payload.
    let (start, end) = (ends[2], ends[3]);
    for at in start..end {
        let mut damaged = bytes.clone();
        damaged[at] ^= 0xff;
        let path = dir.file(&format!("flip-{at}.journal"));
        std::fs::write(&path, &damaged).unwrap();
        let (_, rec) = Journal::open(&path, RUN, 0, FsyncPolicy::Never).unwrap();
        assert_eq!(rec.records, want[..2], "flip at {at}");
        let d = rec.damage.expect("damage reported");
        assert_eq!(d.offset, start, "flip at {at}");
        if at >= start + 2 {
            assert!(
                matches!(d.kind, DamageKind::BadChecksum { .. }),
                "flip at {at}: {d}"
            );
        }
        assert_eq!(rec.truncated_bytes, (bytes.len() - start) as u64);
        assert_eq!(std::fs::metadata(&path).unwrap().len(), start as u64);
    }
}

#[test]
fn another_runs_or_agents_file_is_set_aside_not_replayed_not_deleted() {
    let dir = TempDir::new();
    let path = dir.file("agent-3.journal");
    write_journal(&path, 3, &recs(3));
    let original = std::fs::read(&path).unwrap();

    // Another run.
    let (mut j, rec) = Journal::open(&path, RUN + 1, 3, FsyncPolicy::Always).unwrap();
    let stale1 = dir.file("agent-3.journal.stale-1");
    assert_eq!(rec.stale.as_deref(), Some(stale1.as_path()));
    assert!(rec.records.is_empty() && rec.created);
    assert!(rec.stale_reason.unwrap().contains("belongs to run"));
    assert_eq!(std::fs::read(&stale1).unwrap(), original);
    j.append(&recs(1)[0]).unwrap();
    drop(j);
    let fresh = std::fs::read(&path).unwrap();
    assert_eq!(
        &fresh[..HEADER_LEN],
        &encode_header(&swarmrank_agent::journal::JournalHeader {
            run_id: RUN + 1,
            agent: 3
        })
    );

    // Another agent of that run: set aside again, next free name.
    let (_, rec) = Journal::open(&path, RUN + 1, 4, FsyncPolicy::Always).unwrap();
    assert_eq!(
        rec.stale.as_deref(),
        Some(dir.file("agent-3.journal.stale-2").as_path())
    );
    assert!(rec.records.is_empty());
    assert_eq!(
        std::fs::read(dir.file("agent-3.journal.stale-2")).unwrap(),
        fresh
    );

    // Not a journal at all.
    let junk = dir.file("junk.journal");
    std::fs::write(&junk, b"#!/bin/sh\necho this is not a journal\n").unwrap();
    let (_, rec) = Journal::open(&junk, RUN, 0, FsyncPolicy::Always).unwrap();
    assert!(rec.records.is_empty() && rec.created);
    assert!(rec.stale_reason.unwrap().contains("magic"));
    assert!(dir.file("junk.journal.stale-1").exists());
}

#[test]
fn fsync_policy_parses_and_prints() {
    for (s, p) in [
        ("always", FsyncPolicy::Always),
        ("never", FsyncPolicy::Never),
        ("every:1", FsyncPolicy::Every(1)),
        ("every:64", FsyncPolicy::Every(64)),
    ] {
        assert_eq!(s.parse::<FsyncPolicy>().unwrap(), p);
        assert_eq!(p.to_string(), s);
    }
    for bad in [
        "",
        "Always",
        "every",
        "every:",
        "every:0",
        "every:-1",
        "every:x",
        "sometimes",
    ] {
        let e = bad.parse::<FsyncPolicy>().unwrap_err().to_string();
        assert!(e.contains(&format!("`{bad}`")), "{e}");
        assert!(e.contains("`always`, `every:N`"), "{e}");
    }
}

fn agent_factory() -> impl Fn(u16) -> Agent {
    let g = embedded::load("cumberland").expect("embedded map").graph;
    let costs: Vec<f64> = g
        .edges()
        .iter()
        .map(|e| (e.length_m / 0.5).ceil().max(1.0))
        .collect();
    let ctx: Arc<PatrolContext> = PatrolContext::new(&g, &costs, 3).expect("context");
    move |id| {
        Agent::new(
            &ctx,
            AgentParams {
                id,
                team_size: 3,
                run_id: RUN,
                seed: 11,
                patrol: PatrolKind::Sebs,
                patrol_params: PatrolParams::default(),
                measurement_precision: 25.0,
                gbp: GbpParams::default(),
                fit: Default::default(),
                schedule: Schedule::PerMeasurement(2),
                relay: true,
                relay_cap: 64,
                anti_entropy_every: 0,
                anti_entropy_cap: 0,
                fusion: Default::default(),
            },
        )
        .expect("agent")
    }
}

#[test]
fn replaying_the_journal_rebuilds_the_own_row_bit_for_bit() {
    let make = agent_factory();
    let dir = TempDir::new();
    let path = dir.file("agent-1.journal");
    let (mut j, _) = Journal::open(&path, RUN, 1, FsyncPolicy::Every(3)).unwrap();

    // Run agent 1 for a while, journaling each measurement before handing it over (as the
    // shell does); a peer's messages arrive too, which must not matter for the own row.
    let mut a = make(1);
    let mut peer = make(0);
    let mut out = Vec::new();
    let mut peer_out = Vec::new();
    let start = JournalRecord {
        pose_var: 0.0,
        step: 0,
        node: 4,
        value: 0.31,
    };
    j.append(&start).unwrap();
    let mut node = a.start(0, 4, Some(0.31), &mut out);
    let mut pnode = peer.start(0, 9, Some(0.8), &mut peer_out);
    for step in 1..60u64 {
        let value = ((step * 37) % 101) as f64 / 50.0 - 0.7;
        j.append(&JournalRecord {
            pose_var: 0.0,
            step,
            node: node as u32,
            value,
        })
        .unwrap();
        out.clear();
        node = a.on_arrival(step, node, value, &mut out);
        for env in &peer_out {
            a.on_message(step, env);
        }
        peer_out.clear();
        pnode = peer.on_arrival(step, pnode, value + 0.1, &mut peer_out);
    }
    drop(j);

    let (_, rec) = Journal::open(&path, RUN, 1, FsyncPolicy::Never).unwrap();
    assert_eq!(rec.records.len(), 60);
    let mut b = make(1);
    for r in &rec.records {
        assert!(b.replay_own(r.node as usize, r.value));
    }
    assert_eq!(b.counters().measurements_replayed, 60);
    assert_eq!(b.counters().measurements_taken, 0);
    assert_eq!(b.counters().messages_sent, 0);
    let mut restart_out = Vec::new();
    b.start(60, node, None, &mut restart_out);
    let bits = |e: &swarmrank_agent::estimate::Entry| {
        (
            e.count,
            e.prec_sum.to_bits(),
            e.weighted_sum.to_bits(),
            e.sq_sum.to_bits(),
            e.stamp,
        )
    };
    let want: Vec<_> = a.table().row(1).iter().map(bits).collect();
    let got: Vec<_> = b.table().row(1).iter().map(bits).collect();
    assert_eq!(got, want);
    assert_eq!(b.table().row_version(1), 60);
    // Out-of-graph nodes and broken values are refused, as on arrival.
    assert!(!b.replay_own(10_000, 0.5));
    assert!(!b.replay_own(0, f64::NAN));
    assert_eq!(b.counters().measurements_replayed, 60);
}

proptest! {
    /// The scanner never panics, and what it keeps re-encodes to exactly the trusted prefix.
    #[test]
    fn scan_of_any_bytes_is_a_clean_prefix(bytes in prop::collection::vec(any::<u8>(), 0..200)) {
        let s = scan(&bytes);
        prop_assert!(s.good_len <= bytes.len());
        let mut again = Vec::new();
        for r in &s.records {
            encode_record(r, &mut again);
        }
        prop_assert_eq!(&again[..], &bytes[..s.good_len]);
        prop_assert_eq!(s.damage.is_none(), s.good_len == bytes.len());
    }
}
