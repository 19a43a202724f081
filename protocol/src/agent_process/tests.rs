//! Tests of the agent process loop over in-process queues: stepping, restart from the
//! journal, the end-of-run account.

use std::sync::Arc;

use super::*;
use crate::frames::{FromAgent, Telemetry};
use crate::transport::memory::{LinkRole, MemoryHub};
use swarmrank_agent::estimate::{GbpParams, Schedule};
use swarmrank_agent::machine::AgentParams;
use swarmrank_agent::map::embedded;
use swarmrank_agent::patrol::{PatrolContext, PatrolKind, PatrolParams};

const RUN: u64 = 9;

fn setup() -> (Arc<PatrolContext>, impl Fn(u16) -> Agent) {
    let g = embedded::load("cumberland").expect("embedded map").graph;
    let costs: Vec<f64> = g
        .edges()
        .iter()
        .map(|e| (e.length_m / 0.5).ceil().max(1.0))
        .collect();
    let ctx = PatrolContext::new(&g, &costs, 2).expect("context");
    let c = ctx.clone();
    let make = move |id: u16| {
        let params = AgentParams {
            id,
            team_size: 2,
            run_id: RUN,
            seed: 3,
            patrol: PatrolKind::Sebs,
            patrol_params: PatrolParams::default(),
            measurement_precision: 4.0,
            gbp: GbpParams::default(),
            fit: Default::default(),
            schedule: Schedule::PerMeasurement(3),
            relay: true,
            relay_cap: 64,
            anti_entropy_every: 0,
            anti_entropy_cap: 0,
            fusion: Default::default(),
        };
        Agent::new(&c, params).expect("agent")
    };
    (ctx, make)
}

fn frame(msg: &ToAgent<'_>) -> Vec<u8> {
    let mut b = Vec::new();
    encode_frame(RUN, msg, &mut b).unwrap();
    b
}

/// The shell over the in-process transport answers every frame exactly as the state
/// machine driven directly does, and counts what does not decode.
#[test]
fn shell_over_memory_transport_matches_the_state_machine() {
    let (_ctx, make) = setup();
    // A peer's messages to relay: agent 1 starts on node 7 and measures.
    let mut peer = make(1);
    let mut peer_out = Vec::new();
    peer.start(0, 7, Some(0.3), &mut peer_out);
    let peer_bytes: Vec<Vec<u8>> = peer_out.iter().map(|e| encode(e).unwrap()).collect();
    let batch: Vec<Bytes<'_>> = peer_bytes.iter().map(|b| Bytes(b)).collect();

    let hub = MemoryHub::new();
    let mut world = hub.endpoint().unwrap();
    let w_down = world.add_link("down/0", LinkRole::Send).unwrap();
    let w_up = world.add_link("up", LinkRole::Receive).unwrap();
    let mut t = hub.endpoint().unwrap();
    let down = t.add_link("down/0", LinkRole::Receive).unwrap();
    let up = t.add_link("up", LinkRole::Send).unwrap();

    let inputs = [
        ToAgent::Step {
            step: 0,
            visit: Some(Visit::Start {
                pose_var: 0.0,
                node: 3,
                value: Some(0.4),
            }),
            batch: vec![],
        },
        ToAgent::Step {
            step: 1,
            visit: None,
            batch: batch.clone(),
        },
        ToAgent::Step {
            step: 2,
            visit: Some(Visit::Arrive {
                pose_var: 0.0,
                node: 5,
                value: 0.7,
            }),
            batch: batch.clone(),
        },
    ];
    for f in &inputs {
        world.send(w_down, &frame(f), true).unwrap();
    }
    world.send(w_down, b"\x01\x02 not a frame", true).unwrap();
    world.send(w_down, &frame(&ToAgent::Stop), true).unwrap();

    let mut shell = AgentShell::new(
        make(0),
        ShellLinks {
            down,
            up,
            gbp: None,
        },
        ShellOptions {
            run_id: RUN,
            poll: Duration::from_millis(50),
        },
    );
    let exit = shell
        .run(&mut t, &mut || true, &mut ProcessStats::default)
        .unwrap();
    assert_eq!(exit, ShellExit::Stopped);

    let mut replies = Vec::new();
    let mut final_stats = None;
    let mut table = None;
    let mut last_telemetry = None;
    let mut assembly = crate::table_chunks::TableAssembly::default();
    world
        .receive(
            &mut |r| match decode_frame::<FromAgent<'_>>(r.bytes, RUN).unwrap() {
                FromAgent::Reply {
                    step,
                    next,
                    out,
                    telemetry,
                    ..
                } => replies.push((
                    step,
                    next,
                    out.iter().map(|b| b.to_vec()).collect::<Vec<_>>(),
                    Telemetry::decode(&telemetry).unwrap(),
                )),
                FromAgent::Final { stats, .. } => final_stats = Some(stats),
                FromAgent::Table {
                    offset,
                    total,
                    counts,
                    ..
                } => {
                    assembly.add(offset, total, &counts);
                    table = assembly.complete().map(<[u32]>::to_vec);
                }
                FromAgent::FinalTelemetry { telemetry, .. } => {
                    last_telemetry = Some(Telemetry::decode(&telemetry).unwrap());
                }
                FromAgent::Hello { .. } | FromAgent::Telemetry { .. } => {}
                FromAgent::Settled { .. } => panic!("no settle frame was sent"),
            },
        )
        .unwrap();
    assert_eq!(replies.len(), 3);
    assert_eq!(final_stats.map(|s| s.frames_dropped), Some(1));
    // The estimates as the run left them went ahead of the table.
    assert_eq!(last_telemetry.as_ref(), Some(&replies[2].3));

    // The same inputs straight into a state machine.
    let mut direct = make(0);
    let mut out = Vec::new();
    let n0 = direct.start(0, 3, Some(0.4), &mut out);
    let want0: Vec<Vec<u8>> = out.iter().map(|e| encode(e).unwrap()).collect();
    assert_eq!(replies[0].0, 0);
    assert_eq!(replies[0].1, Some(n0 as u32));
    assert_eq!(replies[0].2, want0);
    for b in &batch {
        direct.on_bytes(1, b);
    }
    assert_eq!((replies[1].1, replies[1].2.len()), (None, 0));
    assert_eq!(replies[1].3.gbp, direct.estimates(EstimatorKind::Gbp));
    for b in &batch {
        direct.on_bytes(2, b);
    }
    out.clear();
    let n2 = direct.on_arrival(2, 5, 0.7, &mut out);
    let want2: Vec<Vec<u8>> = out.iter().map(|e| encode(e).unwrap()).collect();
    assert_eq!(replies[2].1, Some(n2 as u32));
    assert_eq!(replies[2].2, want2);
    let tel = &replies[2].3;
    assert_eq!(tel.simple, direct.estimates(EstimatorKind::Simple));
    assert_eq!(tel.weighted, direct.estimates(EstimatorKind::Weighted));
    assert_eq!(tel.gbp, direct.estimates(EstimatorKind::Gbp));
    assert_eq!(tel.unaries, direct.table().unaries());
    assert_eq!(tel.counters, *direct.counters());
    assert_eq!(table, Some(direct.table().counts()));
    let _ = w_up;
}

/// Replies (step, next, envelopes) and the measurements the agent took, after running a
/// shell over `inputs` then Stop.
fn run_frames(shell: &mut AgentShell, inputs: &[ToAgent<'_>]) -> Vec<(u64, Option<u32>, usize)> {
    let hub = MemoryHub::new();
    let mut world = hub.endpoint().unwrap();
    let w_down = world.add_link("down/0", LinkRole::Send).unwrap();
    let _w_up = world.add_link("up", LinkRole::Receive).unwrap();
    let mut t = hub.endpoint().unwrap();
    let down = t.add_link("down/0", LinkRole::Receive).unwrap();
    let up = t.add_link("up", LinkRole::Send).unwrap();
    shell.links = ShellLinks {
        down,
        up,
        gbp: None,
    };
    for f in inputs {
        world.send(w_down, &frame(f), true).unwrap();
    }
    world.send(w_down, &frame(&ToAgent::Stop), true).unwrap();
    let exit = shell
        .run(&mut t, &mut || true, &mut ProcessStats::default)
        .unwrap();
    assert_eq!(exit, ShellExit::Stopped);
    let mut replies = Vec::new();
    world
        .receive(&mut |r| {
            if let Ok(FromAgent::Reply {
                step, next, out, ..
            }) = decode_frame::<FromAgent<'_>>(r.bytes, RUN)
            {
                replies.push((step, next, out.len()));
            }
        })
        .unwrap();
    replies
}

fn arrive(step: u64, node: u32, value: f64) -> ToAgent<'static> {
    ToAgent::Step {
        step,
        visit: Some(Visit::Arrive {
            node,
            value,
            pose_var: 0.0,
        }),
        batch: vec![],
    }
}

/// A journaled shell appends exactly the measured visits, once each, and a restarted one
/// replays them and does not record a re-sent visit again.
#[test]
fn journaled_shell_records_each_measurement_once_and_survives_a_restart() {
    use swarmrank_agent::journal::{FsyncPolicy, Journal, JournalRecord};
    let (_ctx, make) = setup();
    let dir = std::env::temp_dir().join(format!("swarmrank-shell-test-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("agent-0.journal");
    let opts = ShellOptions {
        run_id: RUN,
        poll: Duration::from_millis(50),
    };
    let links = ShellLinks {
        down: LinkId(0),
        up: LinkId(0),
        gbp: None,
    };
    let (j, rec) = Journal::open(&path, RUN, 0, FsyncPolicy::Always).unwrap();
    assert!(rec.records.is_empty());
    let mut shell = AgentShell::new(make(0), links, opts).with_journal(j, &rec.records);
    let inputs = [
        ToAgent::Step {
            step: 0,
            visit: Some(Visit::Start {
                pose_var: 0.0,
                node: 3,
                value: Some(0.4),
            }),
            batch: vec![],
        },
        ToAgent::Step {
            step: 1,
            visit: None,
            batch: vec![],
        },
        arrive(2, 5, 0.7),
        // The world re-sends an arrival it got no reply for: same step.
        arrive(2, 5, 0.7),
        ToAgent::Step {
            step: 3,
            visit: Some(Visit::Start {
                pose_var: 0.0,
                node: 6,
                value: None,
            }),
            batch: vec![],
        },
        arrive(4, 8, 0.9),
    ];
    let replies = run_frames(&mut shell, &inputs);
    assert_eq!(replies.len(), 6);
    // The duplicate is answered with the target chosen at step 2, and sends nothing.
    assert_eq!(replies[3], (2, replies[2].1, 0));
    assert!(replies[2].2 > 0);
    assert_eq!(shell.duplicate_visits(), 1);
    assert_eq!(shell.agent().counters().measurements_taken, 3);
    assert_eq!(shell.journal_errors(), 0);
    let want = vec![
        JournalRecord {
            pose_var: 0.0,
            step: 0,
            node: 3,
            value: 0.4,
        },
        JournalRecord {
            pose_var: 0.0,
            step: 2,
            node: 5,
            value: 0.7,
        },
        JournalRecord {
            pose_var: 0.0,
            step: 4,
            node: 8,
            value: 0.9,
        },
    ];
    let own_row = shell.agent().table().row(0).to_vec();
    drop(shell);

    // Restart: replay, then the world re-sends the step-4 arrival and goes on.
    let (j, rec) = Journal::open(&path, RUN, 0, FsyncPolicy::Always).unwrap();
    assert_eq!(rec.records, want);
    let mut shell = AgentShell::new(make(0), links, opts).with_journal(j, &rec.records);
    assert_eq!(shell.agent().table().row(0), own_row.as_slice());
    assert_eq!(shell.agent().counters().measurements_replayed, 3);
    let replies = run_frames(&mut shell, &[arrive(4, 8, 0.9), arrive(5, 9, 1.1)]);
    assert_eq!(replies.len(), 2);
    assert!(replies[0].1.is_some() && replies[1].1.is_some());
    assert_eq!(shell.duplicate_visits(), 1);
    assert_eq!(shell.agent().counters().measurements_taken, 1);
    assert_eq!(shell.agent().table().row_version(0), 4);
    drop(shell);
    let (_, rec) = Journal::open(&path, RUN, 0, FsyncPolicy::Never).unwrap();
    assert_eq!(rec.records.len(), 4);
    assert_eq!(rec.records[..3], want[..]);
    assert_eq!(
        rec.records[3],
        JournalRecord {
            pose_var: 0.0,
            step: 5,
            node: 9,
            value: 1.1
        }
    );
    let _ = std::fs::remove_dir_all(&dir);
}
