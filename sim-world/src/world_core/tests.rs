//! The world core with no process: fake agents (a fixed patrol that ignores readings, one
//! marker envelope per visit) answered by hand, a fake clock.

use swarmrank_agent::map::embedded;
use swarmrank_agent::wire::{Envelope, Header, PROTOCOL_VERSION, Payload};
use swarmrank_protocol::frames::{ControlRequest, Visit};

use super::process::RESEND_EVERY;
use super::settle::SETTLE_TIMEOUTS_IN_A_ROW;
use super::*;
use crate::channel::CommsConfig;
use crate::faults::{FaultPlan, parse_fault_flag};
use crate::field::BetaFieldParams;
use crate::world::{World, WorldParams};

const N: usize = 4;
const TIMEOUT: u64 = 1_000;

fn world() -> World {
    let b = embedded::load("grid").expect("embedded map");
    let mut w = World::new(
        &b,
        WorldParams {
            pose: Default::default(),
            cell_size_m: None,
            agents: N,
            seed: 3,
            sigma: 0.1,
            field: BetaFieldParams::default(),
        },
    )
    .expect("world");
    w.place_agents(&[0, 2, 4, 6]).expect("placed");
    w
}

fn core(flags: &[&str], comms: CommsConfig) -> WorldCore {
    let specs: Vec<_> = flags
        .iter()
        .map(|f| parse_fault_flag(f).expect("flag"))
        .collect();
    let plan = FaultPlan::resolve(&specs, N, 400, 5).expect("plan");
    let cfg = CoreConfig {
        steps: 400,
        trace_every: 10,
        step_timeout_ns: TIMEOUT,
        deadline: StepDeadline::Liveness,
        start_timeout_ns: TIMEOUT,
        settle_timeout_ns: TIMEOUT,
        settle_max_steps: 300,
    };
    let mut c = WorldCore::new(world(), cfg, &comms, plan, 5, N);
    c.start(0, &[0, 2, 4, 6]);
    c
}

fn marker(sender: usize, step: u64) -> Envelope {
    Envelope {
        header: Header {
            version: PROTOCOL_VERSION,
            run_id: 1,
            sender: sender as u16,
            seq: step,
            step,
        },
        payload: Payload::Visit {
            node: 0,
            next: step as u16,
        },
    }
}

fn next_node(c: &WorldCore, agent: usize, node: u32) -> u32 {
    (node + 3 + 2 * agent as u32) % c.world().truth().len() as u32
}

/// What the fake agents saw and the driver got, per step.
#[derive(Default)]
struct Log {
    inputs: Vec<AgentInput>,
    controls: Vec<Control>,
    steps: Vec<StepEvent>,
}

/// Answers every output; agents in `silent` never reply; process faults succeed.
fn drive(c: &mut WorldCore, silent: &[usize], log: &mut Log) {
    while let Some(o) = c.poll() {
        match o {
            Output::Control(ctl) => {
                log.controls.push(ctl);
                c.handle_control_done(0, ctl.agent, ctl.request, true);
            }
            Output::Agent(input) => {
                let (a, step) = (input.agent, input.step);
                if let (Some(v), false) = (input.visit, silent.contains(&a)) {
                    let (Visit::Start { node, .. } | Visit::Arrive { node, .. }) = v;
                    let reply = Reply {
                        next: Some(next_node(c, a, node)),
                        out: vec![marker(a, step)],
                    };
                    log.inputs.push(input);
                    c.handle_reply(0, a, step, reply);
                } else {
                    log.inputs.push(input);
                }
            }
            Output::Step(ev) => log.steps.push(ev),
        }
    }
}

/// Runs steps up to `last` (inclusive), timing out open steps at once.
fn run_to(c: &mut WorldCore, last: u64, silent: &[usize], log: &mut Log) {
    drive(c, silent, log);
    let mut now = 0;
    loop {
        if !c.is_closed() {
            now += TIMEOUT;
            c.handle_timeout(now);
            drive(c, silent, log);
            continue;
        }
        if c.step() >= last {
            return;
        }
        c.advance(now);
        drive(c, silent, log);
    }
}

fn inputs_to(log: &Log, a: usize) -> Vec<&AgentInput> {
    log.inputs.iter().filter(|i| i.agent == a).collect()
}

#[test]
fn step_zero_starts_everyone_and_waits_for_every_reply() {
    let mut c = core(&[], CommsConfig::default());
    let starts: Vec<_> = std::iter::from_fn(|| c.poll()).collect();
    assert_eq!(starts.len(), N);
    assert!(!c.is_closed(), "the start step waits for the replies");
    for (a, o) in starts.iter().enumerate() {
        let Output::Agent(i) = o else {
            panic!("expected inputs, got {o:?}")
        };
        assert_eq!((i.agent, i.step), (a, 0));
        assert!(matches!(i.visit, Some(Visit::Start { .. })));
    }
    for a in 0..N {
        assert!(!c.is_closed());
        c.handle_reply(0, a, 0, Reply::default());
    }
    assert!(c.is_closed());
    assert!(matches!(c.poll(), Some(Output::Step(ev)) if ev.step == 0 && !ev.positions.is_empty()));
}

#[test]
fn ideal_channel_delivers_each_step_s_messages_to_everyone_the_next_step() {
    let mut c = core(&[], CommsConfig::default());
    let mut log = Log::default();
    run_to(&mut c, 30, &[], &mut log);
    // Every input of step t carries exactly the markers sent at step t − 1, in agent order.
    for ev in &log.steps {
        let senders: Vec<u64> = log
            .inputs
            .iter()
            .filter(|i| i.step == ev.step + 1)
            .flat_map(|i| i.batch.as_slice().iter().map(|e| e.header.step))
            .collect();
        assert!(senders.iter().all(|&s| s == ev.step), "step {}", ev.step);
    }
    let visits: usize = log.steps.iter().map(|e| e.visits.len()).sum();
    assert!(visits > N, "robots kept patrolling ({visits} visits)");
    assert_eq!(c.ledger_counts().iter().sum::<u32>() as usize, visits);
}

#[test]
fn an_unanswered_arrival_parks_the_robot_is_resent_and_a_late_reply_applies() {
    let mut c = core(&[], CommsConfig::default());
    let mut log = Log::default();
    run_to(&mut c, 1, &[], &mut log);
    // Agent 1 goes silent until its robot has arrived somewhere.
    let mut step = 1;
    let parked_at = loop {
        run_to(&mut c, step + 1, &[1], &mut log);
        step += 1;
        if let Some(ev) = log.steps.iter().find(|e| e.missing.contains(&1)) {
            break ev.step;
        }
        assert!(step < 200, "robot 1 never arrived");
    };
    let node = c.world().target(1);
    run_to(&mut c, parked_at + RESEND_EVERY - 1, &[1], &mut log);
    assert_eq!(c.world().target(1), node, "a parked robot keeps its node");
    let resent = |log: &Log| {
        inputs_to(log, 1)
            .iter()
            .filter(|i| i.step == parked_at)
            .count()
    };
    assert_eq!(resent(&log), 1, "not re-sent before {RESEND_EVERY} steps");
    c.advance(0);
    drive(&mut c, &[1], &mut log);
    assert_eq!(resent(&log), 2, "re-sent after {RESEND_EVERY} steps");
    assert_eq!(c.counters().resends, 1);
    // The late reply sets the target and its envelope goes out as sent now.
    let fate = c.handle_reply(
        0,
        1,
        parked_at,
        Reply {
            next: Some(next_node(&c, 1, node as u32)),
            out: vec![marker(1, parked_at)],
        },
    );
    assert_eq!(fate, ReplyFate::Late);
    assert_ne!(c.world().target(1), node);
    assert_eq!(c.counters().late_replies_applied, 1);
    // A second copy of the same reply is ignored.
    assert_eq!(
        c.handle_reply(0, 1, parked_at, Reply::default()),
        ReplyFate::Ignored
    );
}

#[test]
fn a_killed_agent_gets_nothing_and_its_robot_stays_put_then_restarts_from_its_target() {
    let mut c = core(&["kill:2@20", "restart:2@60"], CommsConfig::default());
    let mut log = Log::default();
    run_to(&mut c, 19, &[], &mut log);
    run_to(&mut c, 20, &[], &mut log);
    let at_kill = c.world().position_m(2);
    let target = c.world().target(2);
    assert_eq!(
        log.controls,
        vec![Control {
            step: 20,
            agent: 2,
            request: ControlRequest::Kill
        }]
    );
    run_to(&mut c, 59, &[], &mut log);
    assert_eq!(
        c.world().position_m(2),
        at_kill,
        "a dead robot does not move"
    );
    assert!(
        inputs_to(&log, 2)
            .iter()
            .all(|i| !(21..60).contains(&i.step)),
        "a dead agent gets no frames"
    );
    run_to(&mut c, 60, &[], &mut log);
    assert_eq!(log.controls.len(), 2);
    let first = inputs_to(&log, 2)
        .into_iter()
        .find(|i| i.step == 60)
        .expect("the restarted agent gets a frame at its restart step");
    match first.visit {
        Some(Visit::Start {
            node, value: None, ..
        }) => assert_eq!(node as usize, target),
        Some(Visit::Arrive { node, .. }) => assert_eq!(node as usize, target),
        other => panic!("restart visit {other:?}"),
    }
    assert_eq!(c.applied_faults().len(), 2);
}

#[test]
fn a_paused_agent_gets_nothing_then_everything_in_one_frame_at_resume() {
    let mut c = core(&["pause:3@10..80"], CommsConfig::default());
    let mut log = Log::default();
    run_to(&mut c, 79, &[], &mut log);
    assert!(c.is_paused(3));
    assert!(
        inputs_to(&log, 3)
            .iter()
            .all(|i| !(10..80).contains(&i.step))
    );
    // Its robot arrived while paused: the visit was recorded with its own node as target.
    let held = log
        .steps
        .iter()
        .flat_map(|e| e.visits.iter())
        .find(|v| v.agent == 3 && v.step >= 10)
        .copied()
        .expect("robot 3 arrived while paused");
    assert_eq!(held.next, held.node);
    run_to(&mut c, 80, &[], &mut log);
    let resume = inputs_to(&log, 3)
        .into_iter()
        .find(|i| i.step == 80)
        .expect("a frame at resume");
    assert!(
        matches!(resume.visit, Some(Visit::Arrive { node, .. }) if node == held.node),
        "the held arrival comes with the resume frame"
    );
    // Everything the others sent from step 9 to 79 reached it (ideal channel).
    let sent: usize = log
        .inputs
        .iter()
        .filter(|i| i.agent != 3 && i.visit.is_some() && (9..80).contains(&i.step))
        .count();
    assert!(resume.batch.as_slice().len() >= sent);
}

#[test]
fn a_sensor_fault_from_step_0_holds_from_the_start_readings_on() {
    let mut c = core(&["stuck:1=0.75@0..30"], CommsConfig::default());
    let mut log = Log::default();
    run_to(&mut c, 40, &[], &mut log);
    let start = log
        .inputs
        .iter()
        .find(|i| i.agent == 1 && i.step == 0)
        .and_then(|i| i.visit);
    assert_eq!(
        start,
        Some(Visit::Start {
            pose_var: 0.0,
            node: 2,
            value: Some(0.75)
        })
    );
    let readings: Vec<(u64, f64)> = log
        .steps
        .iter()
        .flat_map(|e| e.visits.iter())
        .filter(|v| v.agent == 1)
        .map(|v| (v.step, v.value))
        .collect();
    assert!(readings.iter().any(|&(s, _)| s >= 30));
    for (step, value) in readings {
        assert_eq!(value == 0.75, step < 30, "step {step}: {value}");
    }
    let applied: Vec<u64> = c.applied_faults().iter().map(|f| f.step).collect();
    assert_eq!(applied, vec![0, 30]);
}

#[test]
fn channel_faults_go_to_the_relay_and_sensor_faults_to_the_world() {
    let mut c = core(&["loss:1@5", "stuck:0=0.75@1..400"], CommsConfig::default());
    let mut log = Log::default();
    run_to(&mut c, 60, &[], &mut log);
    let late: Vec<_> = log.inputs.iter().filter(|i| i.step > 6).collect();
    assert!(
        late.iter().all(|i| i.batch.is_empty()),
        "loss 1 delivers nothing"
    );
    let stats = c.relay().stats().expect("channel model");
    assert!(stats.dropped_loss > 0);
    let stuck: Vec<f64> = log
        .steps
        .iter()
        .flat_map(|e| e.visits.iter())
        .filter(|v| v.agent == 0 && v.step >= 1)
        .map(|v| v.value)
        .collect();
    assert!(!stuck.is_empty() && stuck.iter().all(|&v| v == 0.75));
    assert_eq!(c.applied_faults().len(), 2);
}

#[test]
fn a_step_times_out_on_the_fake_clock_only() {
    let mut c = core(&[], CommsConfig::default());
    let _ = std::iter::from_fn(|| c.poll()).count();
    assert_eq!(c.poll_timeout(), Some(TIMEOUT));
    c.handle_timeout(TIMEOUT - 1);
    assert!(!c.is_closed());
    c.handle_timeout(TIMEOUT);
    assert!(c.is_closed());
    let Some(Output::Step(ev)) = c.poll() else {
        panic!("the step closed")
    };
    assert_eq!(ev.missing, vec![0, 1, 2, 3]);
    assert_eq!(c.counters().step_timeouts, 1);
}

#[test]
fn each_reply_pushes_the_deadline_so_busy_agents_are_waited_for() {
    let mut c = core(&[], CommsConfig::default());
    let _ = std::iter::from_fn(|| c.poll()).count();
    // Agents 0..3 answer the start one after another, each just before the deadline.
    for a in 0..N - 1 {
        let now = (a as u64 + 1) * (TIMEOUT - 1);
        c.handle_timeout(now);
        assert!(!c.is_closed(), "agent {a} answered in time");
        assert_eq!(
            c.handle_reply(now, a, 0, Reply::default()),
            ReplyFate::Taken
        );
        assert_eq!(c.poll_timeout(), Some(now + TIMEOUT));
    }
    // The last agent stays silent: the step closes one timeout after the last reply.
    let last = (N as u64 - 1) * (TIMEOUT - 1);
    c.handle_timeout(last + TIMEOUT - 1);
    assert!(!c.is_closed());
    c.handle_timeout(last + TIMEOUT);
    assert!(c.is_closed());
    let Some(Output::Step(ev)) = c.poll() else {
        panic!("the step closed")
    };
    assert_eq!(ev.missing, vec![N - 1]);
    assert_eq!(c.counters().step_timeouts, 1);
}

#[test]
fn the_same_inputs_give_the_same_outputs() {
    let run = || {
        let comms = CommsConfig {
            loss: 0.3,
            jitter_steps: 2,
            ..CommsConfig::default()
        };
        let mut c = core(&["kill:1@30", "restart:1@90", "pause:2@40..70"], comms);
        let mut log = Log::default();
        run_to(&mut c, 200, &[], &mut log);
        (log.steps, c.ledger_counts())
    };
    assert_eq!(run(), run());
}

/// Answers one settle step: agents in `empty` hold nothing, the others every measurement.
fn answer_settle(c: &mut WorldCore, empty: &[usize]) -> Vec<AgentInput> {
    let ledger = c.ledger_counts();
    let nodes = c.world().truth().len();
    let inputs: Vec<AgentInput> = std::iter::from_fn(|| c.poll())
        .filter_map(|o| match o {
            Output::Agent(i) => Some(i),
            _ => None,
        })
        .collect();
    for i in &inputs {
        let counts = if empty.contains(&i.agent) {
            vec![0; ledger.len()]
        } else {
            ledger.clone()
        };
        let rows = counts
            .chunks(nodes)
            .map(|r| r.iter().map(|&c| u64::from(c)).sum())
            .collect();
        let answer = SettledAnswer {
            rows,
            quiet: true,
            counts: i.census.then_some(counts),
        };
        c.handle_settled(i.agent, i.step, Reply::default(), answer);
    }
    inputs
}

#[test]
fn the_settle_phase_takes_a_census_then_ends_when_every_table_is_whole() {
    let mut c = core(&[], CommsConfig::default());
    let mut log = Log::default();
    run_to(&mut c, 20, &[], &mut log);
    let stop = c.step();
    let taken: u64 = c.ledger_counts().iter().map(|&n| u64::from(n)).sum();
    let in_flight = c.relay().in_flight();
    c.begin_settle(0);
    let census = answer_settle(&mut c, &[0]);
    assert_eq!(census.len(), N);
    assert!(
        census
            .iter()
            .all(|i| i.settle && i.census && i.batch.is_empty())
    );
    assert!(
        census
            .iter()
            .all(|i| i.visit.is_none() && i.step == stop + 1)
    );
    assert!(c.is_closed() && !c.settle_done());
    let r = c.settle_report().expect("settling");
    assert_eq!(
        r.pending_at_stop,
        Some(taken),
        "agent 0 held nothing at the stop"
    );
    // The next step delivers what the last patrol step sent; now every table is whole.
    c.advance(0);
    let second = answer_settle(&mut c, &[]);
    assert!(second.iter().all(|i| i.settle && !i.census));
    assert!(
        second.iter().all(|i| i.batch.as_slice().len() == in_flight),
        "what was in flight at the stop is delivered"
    );
    assert!(c.settle_done());
    let r = c.settle_report().expect("settled");
    assert_eq!((r.steps, r.complete), (2, true));
    assert_eq!(c.world().now(), stop, "robots stay put while settling");
}

/// An agent paused at the stop gives no census: the pending count leaves it out, and the
/// report names it rather than pretending its table was checked.
#[test]
fn an_agent_paused_at_the_stop_is_named_as_unchecked_by_the_census() {
    let mut c = core(&["pause:2@10..300"], CommsConfig::default());
    let mut log = Log::default();
    run_to(&mut c, 20, &[], &mut log);
    assert!(c.is_paused(2));
    c.begin_settle(0);
    let census = answer_settle(&mut c, &[]);
    assert!(
        census.iter().all(|i| i.agent != 2),
        "a paused agent gets no frame"
    );
    let r = c.settle_report().expect("settling");
    assert_eq!(r.unchecked_at_stop, [2]);
    assert_eq!(r.pending_at_stop, Some(0), "the others held everything");
    // With every agent answering, nobody is unchecked.
    let mut c = core(&[], CommsConfig::default());
    run_to(&mut c, 20, &[], &mut log);
    c.begin_settle(0);
    answer_settle(&mut c, &[]);
    let r = c.settle_report().expect("settling");
    assert!(r.unchecked_at_stop.is_empty());
}

#[test]
fn settling_stops_at_its_bound_or_after_repeated_timeouts() {
    let mut c = core(&[], CommsConfig::default());
    let mut log = Log::default();
    run_to(&mut c, 10, &[], &mut log);
    c.begin_settle(0);
    while !c.settle_done() {
        answer_settle(&mut c, &[1]);
        if !c.settle_done() {
            c.advance(0);
        }
    }
    let r = c.settle_report().expect("settled");
    assert_eq!((r.steps, r.complete), (300, false));
    // Settle steps nobody answers end the phase after SETTLE_TIMEOUTS_IN_A_ROW deadlines.
    let mut c = core(&[], CommsConfig::default());
    run_to(&mut c, 10, &[], &mut log);
    c.begin_settle(0);
    let mut now = 0;
    for k in 1..=SETTLE_TIMEOUTS_IN_A_ROW {
        let _ = std::iter::from_fn(|| c.poll()).count();
        now += TIMEOUT;
        c.handle_timeout(now);
        assert_eq!(c.settle_done(), k == SETTLE_TIMEOUTS_IN_A_ROW, "after {k}");
        if !c.settle_done() {
            c.advance(now);
        }
    }
    assert_eq!(c.settle_report().map(|r| r.complete), Some(false));
    // One slow settle step does not end it: the next answers and the tables are whole.
    let mut c = core(&[], CommsConfig::default());
    run_to(&mut c, 10, &[], &mut log);
    c.begin_settle(0);
    let _ = std::iter::from_fn(|| c.poll()).count();
    c.handle_timeout(TIMEOUT);
    assert!(!c.settle_done());
    c.advance(TIMEOUT);
    answer_settle(&mut c, &[]);
    assert!(c.settle_done());
    assert_eq!(
        c.settle_report().map(|r| (r.steps, r.complete)),
        Some((2, true))
    );
}

#[test]
fn every_agent_down_with_a_restart_planned_is_not_the_end_of_the_run() {
    let kills: Vec<String> = (0..N).map(|a| format!("kill:{a}@50")).collect();
    let mut flags: Vec<&str> = kills.iter().map(String::as_str).collect();
    flags.push("restart:1@60");
    let mut c = core(&flags, CommsConfig::default());
    let mut log = Log::default();
    run_to(&mut c, 50, &[], &mut log);
    assert!(c.all_dead(), "every agent is down at 50");
    assert!(
        !c.all_dead_for_good(),
        "agent 1 comes back at 60: the steps must go on"
    );
    run_to(&mut c, 59, &[], &mut log);
    assert!(c.all_dead() && !c.all_dead_for_good());
    run_to(&mut c, 60, &[], &mut log);
    assert!(c.is_alive(1) && !c.all_dead());
    let restarted = inputs_to(&log, 1).into_iter().any(|i| i.step == 60);
    assert!(restarted, "the restarted agent gets its frame at 60");
    // Without a restart ahead, everyone down is the end.
    let mut c = core(&flags[..N], CommsConfig::default());
    let mut log = Log::default();
    run_to(&mut c, 50, &[], &mut log);
    assert!(c.all_dead_for_good());
}

/// Runs a core in `rounds` exchange rounds a step to `last`, every frame answered with a
/// marker of its step (visit or not); returns every input.
fn run_rounds(comms: CommsConfig, rounds: u32, last: u64) -> Vec<AgentInput> {
    let plan = FaultPlan::resolve(&[], N, 400, 5).expect("plan");
    let cfg = CoreConfig {
        steps: 400,
        trace_every: 10,
        step_timeout_ns: TIMEOUT,
        deadline: StepDeadline::Liveness,
        start_timeout_ns: TIMEOUT,
        settle_timeout_ns: TIMEOUT,
        settle_max_steps: 0,
    };
    let mut c = WorldCore::new(world(), cfg, &comms, plan, 5, N).with_rounds_per_step(rounds);
    c.start(0, &[0, 2, 4, 6]);
    let mut inputs = Vec::new();
    loop {
        while let Some(o) = c.poll() {
            if let Output::Agent(input) = o {
                let (a, step) = (input.agent, input.step);
                let next = input.visit.map(|v| {
                    let (Visit::Start { node, .. } | Visit::Arrive { node, .. }) = v;
                    next_node(&c, a, node)
                });
                inputs.push(input);
                let reply = Reply {
                    next,
                    out: vec![marker(a, step)],
                };
                assert_eq!(c.handle_reply(0, a, step, reply), ReplyFate::Taken);
            }
        }
        assert!(c.is_closed(), "every frame was answered");
        if c.step() >= last {
            return inputs;
        }
        c.advance(0);
    }
}

#[test]
fn exchange_rounds_give_everyone_a_frame_each_round_and_hop_within_the_step() {
    let inputs = run_rounds(CommsConfig::default(), 3, 20);
    for step in 1..=20u64 {
        let of_step: Vec<_> = inputs.iter().filter(|i| i.step == step).collect();
        assert_eq!(
            of_step.len(),
            3 * N,
            "step {step}: one frame per agent and round"
        );
        for (k, i) in of_step.iter().enumerate() {
            let round = k / N;
            let stamps: Vec<u64> = i.batch.as_slice().iter().map(|e| e.header.step).collect();
            // Round 0 carries the last round of the step before; later rounds this step's.
            let want = if round == 0 { step - 1 } else { step };
            assert_eq!(stamps, vec![want; N], "step {step} round {round}");
        }
    }
    // With a step of latency nothing sent in a step arrives within it.
    let slow = CommsConfig {
        latency_steps: 1,
        ..CommsConfig::default()
    };
    for i in run_rounds(slow, 3, 20) {
        assert!(i.batch.as_slice().iter().all(|e| e.header.step < i.step));
    }
}

/// A fixed deadline (realtime): an agent that never answers holds a step of exchange rounds
/// for one timeout from its opening, every round included; with the lockstep's liveness
/// deadline each round's replies push it on (a SIGSTOPped agent slowed a 50 Hz gbp launch
/// to 6 steps/s, one timeout per round).
#[test]
fn a_fixed_deadline_closes_a_step_and_all_its_rounds_one_timeout_after_it_opened() {
    let silent = N - 1;
    let answer = |c: &mut WorldCore, now: u64| {
        while let Some(o) = c.poll() {
            if let Output::Agent(input) = o
                && input.agent != silent
            {
                let next = input.visit.map(|v| {
                    let (Visit::Start { node, .. } | Visit::Arrive { node, .. }) = v;
                    next_node(c, input.agent, node)
                });
                let reply = Reply {
                    next,
                    out: vec![marker(input.agent, input.step)],
                };
                c.handle_reply(now, input.agent, input.step, reply);
            }
        }
    };
    for deadline in [StepDeadline::Fixed, StepDeadline::Liveness] {
        let plan = FaultPlan::resolve(&[], N, 400, 5).expect("plan");
        let cfg = CoreConfig {
            steps: 400,
            trace_every: 10,
            step_timeout_ns: TIMEOUT,
            deadline,
            start_timeout_ns: TIMEOUT,
            settle_timeout_ns: TIMEOUT,
            settle_max_steps: 0,
        };
        let mut c = WorldCore::new(world(), cfg, &CommsConfig::default(), plan, 5, N)
            .with_rounds_per_step(4);
        c.start(0, &[0, 2, 4, 6]);
        // The start, its rounds included, closes at the latest a timeout after each round.
        for k in 1..=8 {
            answer(&mut c, (k - 1) * TIMEOUT);
            c.handle_timeout(k * TIMEOUT);
        }
        assert!(c.is_closed(), "the start closed");
        let opened = 10 * TIMEOUT;
        c.advance(opened);
        // The live agents answer every round just before the step's timeout runs out.
        let now = opened + TIMEOUT - 1;
        for _ in 0..8 {
            answer(&mut c, now);
            c.handle_timeout(opened + TIMEOUT);
        }
        assert_eq!(
            c.is_closed(),
            deadline == StepDeadline::Fixed,
            "{deadline:?}: the step is closed one timeout after it opened"
        );
    }
}
