//! The world's realtime role for ONE agent, pure: what `swarmrank-world`'s realtime stepper
//! does for every simulated robot, done by the bridge for its rover from real observations.
//!
//! * Until the agent process has said `Hello` (its ports exist), nothing is sent: a frame
//!   sent earlier could be lost, and a `Step` must not be.
//! * Ticks: one `Tick { step }` per new step of the realtime clock (`tick_hz`, no catch-up).
//! * Visits: the first arrival (the rover drives to the nearest patrol node first) becomes
//!   `Step { visit: Start { node, value } }`; every later arrival with a measurement becomes
//!   `Step { visit: Arrive { node, value } }`, `value` being the mean RSSI (dBm) of the dwell.
//!   An arrival whose dwell had no RSSI reading cannot be an `Arrive` (it needs a value): it
//!   is sent as `Start { node, value: None }`, which gives the rover a new target without
//!   recording anything. Any node counts, not only the target (the rover stopped there; its
//!   measurement is real, and the patrol continues from where it is).
//! * One `Step` is outstanding at a time; further visits queue. The `Reply`'s `next` becomes
//!   the navigation goal. A `Step` unanswered for [`WorldLink::RESEND_MS`] is sent again.
//! * A `Hello` from a new process (the supervisor restarted the agent) starts over: the next
//!   visit is a `Start` again — the queued one if any, else `Start { last node, None }`.
//! * Frames of other agents (a shared iceoryx2 prefix carries every rover's `up` link) are
//!   ignored; frames that do not decode are dropped and counted.
//!
//! The hello gate, the outstanding visit with its re-send schedule, the matching of replies
//! by step and the first-visit rule are the agent crate's [`AgentContact`] (the world core
//! uses the same parts for its simulated robots); the queue of arrivals, the ticks and the
//! goals are the bridge's.

use std::collections::VecDeque;

use swarmrank_agent::map::{NodeId, PatrolGraph};
use swarmrank_protocol::contact::{AgentContact, FirstVisit, Hello};
use swarmrank_protocol::frames::{
    FromAgent, ProcessStats, Telemetry, ToAgent, Visit, decode_frame, encode_frame,
};

use super::arrival::Observation;

/// What the bridge must do.
#[derive(Debug, Clone, PartialEq)]
pub enum Output {
    /// Send these frame bytes on the agent's `down` link.
    Frame(Vec<u8>),
    /// Drive to this node.
    Goal(NodeId),
}

/// Counters of the link.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct WorldLinkStats {
    pub ticks_sent: u64,
    pub steps_sent: u64,
    pub steps_resent: u64,
    pub replies: u64,
    pub telemetry_frames: u64,
    pub hellos: u64,
    pub agent_restarts_seen: u64,
    /// Frames of this run and robot that did not decode, or Hellos from an unexpected pid.
    pub frames_dropped: u64,
    /// Arrivals without a measurement (sent as `Start { value: None }`).
    pub arrivals_without_value: u64,
}

/// The state machine (module docs).
#[derive(Debug, Clone)]
pub struct WorldLink {
    robot: u16,
    run_id: u64,
    nodes: Vec<(f64, f64)>,
    /// The agent process: its hello, its outstanding `Step` (re-sent every
    /// [`WorldLink::RESEND_MS`]), whether its incarnation started.
    contact: AgentContact,
    step: u64,
    last_tick: Option<u64>,
    queue: VecDeque<Visit>,
    target: Option<NodeId>,
    last_node: Option<NodeId>,
    initial_goal: bool,
    /// The latest telemetry blob and the step of the frame that carried it.
    telemetry: Option<(u64, Vec<u8>)>,
    final_stats: Option<ProcessStats>,
    stats: WorldLinkStats,
    buf: Vec<u8>,
}

impl WorldLink {
    /// A `Step` without a reply after this long is sent again, ms.
    pub const RESEND_MS: u64 = 5000;

    pub fn new(graph: &PatrolGraph, robot: u16, run_id: u64) -> Self {
        WorldLink {
            robot,
            run_id,
            nodes: graph.nodes().iter().map(|n| (n.x, n.y)).collect(),
            contact: AgentContact::new(Self::RESEND_MS, FirstVisit::Start),
            step: 0,
            last_tick: None,
            queue: VecDeque::new(),
            target: None,
            last_node: None,
            initial_goal: false,
            telemetry: None,
            final_stats: None,
            stats: WorldLinkStats::default(),
            buf: Vec::new(),
        }
    }

    pub fn stats(&self) -> &WorldLinkStats {
        &self.stats
    }

    /// The current navigation target.
    pub fn target(&self) -> Option<NodeId> {
        self.target
    }

    /// Whether the agent process has said hello and got its `Start`.
    pub fn agent_started(&self) -> bool {
        self.contact.greeted() && self.contact.started()
    }

    /// Visits not yet answered (queued or outstanding).
    pub fn backlog(&self) -> usize {
        self.queue.len() + usize::from(self.contact.awaiting())
    }

    /// The agent's latest telemetry (estimates, table unaries, counters), decoded.
    pub fn telemetry(&self) -> Option<Telemetry> {
        self.telemetry
            .as_ref()
            .and_then(|(_, b)| Telemetry::decode(b).ok())
    }

    /// The latest telemetry undecoded, with the agent step it was sent at (for a consumer
    /// that decodes it only when it needs to, and counts what does not decode).
    pub fn telemetry_bytes(&self) -> Option<(u64, &[u8])> {
        self.telemetry.as_ref().map(|(s, b)| (*s, b.as_slice()))
    }

    /// The agent's end-of-run account, once it sent it.
    pub fn final_stats(&self) -> Option<ProcessStats> {
        self.final_stats
    }

    /// The supervisor (re)started the agent as `pid`: only its Hello counts from now on.
    pub fn expect_agent(&mut self, pid: u32) {
        self.contact.expect(pid);
    }

    fn nearest_node(&self, x: f64, y: f64) -> Option<NodeId> {
        let mut best: Option<(f64, NodeId)> = None;
        for (i, &(nx, ny)) in self.nodes.iter().enumerate() {
            let d = (nx - x).hypot(ny - y);
            if best.is_none_or(|(bd, _)| d < bd) {
                best = Some((d, i));
            }
        }
        best.map(|(_, i)| i)
    }

    /// Observations of the arrival detector (one `on_pose` batch: an `Arrival` is followed by
    /// its `Measurement` when the dwell had readings). The first position sends the rover to
    /// the nearest node.
    pub fn on_observations(&mut self, obs: &[Observation], out: &mut Vec<Output>) {
        for (i, o) in obs.iter().enumerate() {
            match *o {
                Observation::Position { x, y, .. } => {
                    if !self.initial_goal && self.target.is_none() {
                        self.initial_goal = true;
                        if let Some(n) = self.nearest_node(x, y) {
                            out.push(Output::Goal(n));
                        }
                    }
                }
                Observation::Arrival { node, .. } => {
                    let value = obs[i + 1..].iter().find_map(|m| match *m {
                        Observation::Measurement {
                            node: mn,
                            value,
                            pose_var,
                            ..
                        } if mn == node => Some((value, pose_var)),
                        _ => None,
                    });
                    self.last_node = Some(node);
                    let node32 = node as u32;
                    let visit = match value {
                        Some((v, pose_var)) => Visit::Arrive {
                            node: node32,
                            value: v,
                            pose_var,
                        },
                        None => {
                            self.stats.arrivals_without_value += 1;
                            Visit::Start {
                                node: node32,
                                value: None,
                                pose_var: 0.0,
                            }
                        }
                    };
                    self.queue.push_back(visit);
                }
                Observation::Measurement { .. } => {}
            }
        }
    }

    /// A frame from the `up` link (any agent's).
    pub fn on_agent_frame(&mut self, bytes: &[u8], out: &mut Vec<Output>) {
        let frame: FromAgent<'_> = match decode_frame(bytes, self.run_id) {
            Ok(f) => f,
            Err(_) => {
                self.stats.frames_dropped += 1;
                return;
            }
        };
        match frame {
            FromAgent::Hello { agent, pid } if agent == self.robot => {
                self.stats.hellos += 1;
                match self.contact.on_hello(pid) {
                    Hello::Refused => self.stats.frames_dropped += 1,
                    Hello::Repeat => {}
                    Hello::First => self.new_incarnation(),
                    Hello::NewIncarnation => {
                        self.stats.agent_restarts_seen += 1;
                        self.new_incarnation();
                    }
                }
            }
            FromAgent::Reply {
                agent,
                step,
                next,
                telemetry,
                ..
            } if agent == self.robot => {
                self.stats.replies += 1;
                self.telemetry = Some((step, telemetry.to_vec()));
                let answered = self.contact.answer(step).is_some();
                if answered && let Some(n) = next {
                    let n = n as usize;
                    if n < self.nodes.len() {
                        self.target = Some(n);
                        out.push(Output::Goal(n));
                    } else {
                        self.stats.frames_dropped += 1;
                    }
                }
            }
            FromAgent::Telemetry {
                agent,
                step,
                telemetry,
            } if agent == self.robot => {
                self.stats.telemetry_frames += 1;
                self.telemetry = Some((step, telemetry.to_vec()));
            }
            FromAgent::Final { agent, stats } if agent == self.robot => {
                self.final_stats = Some(stats);
                // Its account is read: it may exit.
                self.send(&ToAgent::Release, out);
            }
            _ => {}
        }
    }

    /// A first or new agent process: its first visit is a `Start` (the contact's rule) — the
    /// one the old process left unanswered, else the queued one, else one at the last node.
    fn new_incarnation(&mut self) {
        if let Some(visit) = self.contact.take_unanswered() {
            // The old process may have died before answering: ask the new one.
            self.queue.push_front(visit);
        }
        if self.queue.is_empty()
            && let Some(node) = self.last_node
        {
            self.queue.push_back(self.contact.idle_start(node as u32));
        }
        // Greet it at once, so it stops repeating its hello.
        self.last_tick = None;
    }

    fn send(&mut self, frame: &ToAgent<'_>, out: &mut Vec<Output>) {
        if encode_frame(self.run_id, frame, &mut self.buf).is_ok() {
            out.push(Output::Frame(self.buf.clone()));
        }
    }

    /// Advances the clock to `step` (ticks since the start) at `now_ms`; sends what is due.
    pub fn poll(&mut self, step: u64, now_ms: u64, out: &mut Vec<Output>) {
        self.step = self.step.max(step);
        if !self.contact.greeted() {
            return;
        }
        if let Some(u) = self.contact.due(now_ms) {
            self.stats.steps_resent += 1;
            let f = ToAgent::Step {
                step: u.step,
                visit: Some(u.visit),
                batch: Vec::new(),
            };
            self.send(&f, out);
        }
        if !self.contact.awaiting()
            && let Some(visit) = self.queue.pop_front()
        {
            let step = self.step;
            let visit = self.contact.send(step, visit, now_ms);
            self.stats.steps_sent += 1;
            self.last_tick = Some(step);
            let f = ToAgent::Step {
                step,
                visit: Some(visit),
                batch: Vec::new(),
            };
            self.send(&f, out);
            return;
        }
        if self.last_tick != Some(self.step) {
            self.last_tick = Some(self.step);
            self.stats.ticks_sent += 1;
            let f = ToAgent::Tick { step: self.step };
            self.send(&f, out);
        }
    }

    /// The frame that stops the agent.
    pub fn stop_frame(&mut self) -> Vec<u8> {
        let mut out = Vec::new();
        self.send(&ToAgent::Stop, &mut out);
        match out.pop() {
            Some(Output::Frame(b)) => b,
            _ => Vec::new(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use swarmrank_agent::map::embedded;
    use swarmrank_protocol::frames::Bytes;

    const RUN: u64 = 77;

    fn agent_frame(f: &FromAgent<'_>) -> Vec<u8> {
        let mut b = Vec::new();
        encode_frame(RUN, f, &mut b).unwrap();
        b
    }

    fn frames(out: &[Output]) -> Vec<ToAgent<'_>> {
        out.iter()
            .filter_map(|o| match o {
                Output::Frame(b) => Some(decode_frame::<ToAgent<'_>>(b, RUN).unwrap()),
                Output::Goal(_) => None,
            })
            .collect()
    }

    fn goals(out: &[Output]) -> Vec<NodeId> {
        out.iter()
            .filter_map(|o| match o {
                Output::Goal(n) => Some(*n),
                Output::Frame(_) => None,
            })
            .collect()
    }

    fn arrival(node: NodeId, value: Option<f64>) -> Vec<Observation> {
        let mut v = vec![Observation::Arrival { t_ms: 1, node }];
        if let Some(value) = value {
            v.push(Observation::Measurement {
                t_ms: 1,
                node,
                value,
                samples: 20,
                window_start_ms: 0,
                window_end_ms: 1,
                pose_var: 0.0,
            });
        }
        v
    }

    fn reply(step: u64, next: u32) -> Vec<u8> {
        agent_frame(&FromAgent::Reply {
            agent: 2,
            step,
            next: Some(next),
            out: Vec::new(),
            telemetry: Bytes(&[]),
        })
    }

    #[test]
    fn start_arrive_ticks_and_goals_follow_the_world_protocol() {
        let g = embedded::load("lobby").unwrap().graph;
        let mut w = WorldLink::new(&g, 2, RUN);
        let mut out = Vec::new();
        // First pose: off the graph near node 5 → goal to node 5; nothing to the agent yet.
        let (x5, y5) = (g.node(5).x + 0.4, g.node(5).y);
        w.on_observations(
            &[Observation::Position {
                t_ms: 0,
                x: x5,
                y: y5,
                yaw: 0.0,
            }],
            &mut out,
        );
        w.poll(1, 100, &mut out);
        assert_eq!(goals(&out), vec![5]);
        assert!(frames(&out).is_empty(), "nothing before the hello");
        out.clear();
        // Another agent's hello is ignored; ours greets with a tick.
        w.on_agent_frame(
            &agent_frame(&FromAgent::Hello { agent: 1, pid: 9 }),
            &mut out,
        );
        w.poll(1, 100, &mut out);
        assert!(frames(&out).is_empty());
        w.on_agent_frame(
            &agent_frame(&FromAgent::Hello { agent: 2, pid: 10 }),
            &mut out,
        );
        w.poll(1, 100, &mut out);
        assert_eq!(frames(&out), vec![ToAgent::Tick { step: 1 }]);
        out.clear();
        w.poll(1, 150, &mut out);
        assert!(out.is_empty(), "one tick per step");
        // Arrival at 5 with a measurement: the Start.
        w.on_observations(&arrival(5, Some(-61.5)), &mut out);
        w.poll(3, 300, &mut out);
        assert_eq!(
            frames(&out),
            vec![ToAgent::Step {
                step: 3,
                visit: Some(Visit::Start {
                    pose_var: 0.0,
                    node: 5,
                    value: Some(-61.5)
                }),
                batch: vec![]
            }]
        );
        out.clear();
        // A visit while one is outstanding waits.
        w.on_observations(&arrival(6, Some(-70.0)), &mut out);
        w.poll(4, 400, &mut out);
        assert_eq!(frames(&out), vec![ToAgent::Tick { step: 4 }]);
        out.clear();
        // A reply for another step is not ours to act on; the right one sets the goal.
        assert_eq!(w.telemetry_bytes(), None);
        w.on_agent_frame(&reply(2, 9), &mut out);
        assert!(goals(&out).is_empty());
        w.on_agent_frame(&reply(3, 6), &mut out);
        assert_eq!(goals(&out), vec![6]);
        assert_eq!(
            w.telemetry_bytes(),
            Some((3, &[][..])),
            "the step of the reply"
        );
        assert_eq!(w.target(), Some(6));
        out.clear();
        w.poll(5, 500, &mut out);
        assert_eq!(
            frames(&out),
            vec![ToAgent::Step {
                step: 5,
                visit: Some(Visit::Arrive {
                    pose_var: 0.0,
                    node: 6,
                    value: -70.0
                }),
                batch: vec![]
            }]
        );
        // Garbage is counted.
        w.on_agent_frame(b"\x00\x01garbage", &mut out);
        assert_eq!(w.stats().frames_dropped, 1);
    }

    #[test]
    fn unanswered_steps_are_resent_and_a_restarted_agent_gets_a_new_start() {
        let g = embedded::load("lobby").unwrap().graph;
        let mut w = WorldLink::new(&g, 2, RUN);
        w.expect_agent(10);
        let mut out = Vec::new();
        w.on_agent_frame(
            &agent_frame(&FromAgent::Hello { agent: 2, pid: 10 }),
            &mut out,
        );
        w.on_observations(&arrival(4, Some(-50.0)), &mut out);
        w.poll(1, 0, &mut out);
        out.clear();
        w.poll(2, WorldLink::RESEND_MS, &mut out);
        assert_eq!(w.stats().steps_resent, 1);
        assert!(matches!(
            frames(&out)[0],
            ToAgent::Step {
                step: 1,
                visit: Some(Visit::Start { node: 4, .. }),
                ..
            }
        ));
        w.on_agent_frame(&reply(1, 3), &mut out);
        // No RSSI at node 3: a Start without a value.
        w.on_observations(&arrival(3, None), &mut out);
        w.poll(3, 6000, &mut out);
        w.on_agent_frame(&reply(3, 2), &mut out);
        assert_eq!(w.stats().arrivals_without_value, 1);
        out.clear();
        // A hello from a pid the supervisor did not start is refused; the restart's counts.
        w.on_agent_frame(
            &agent_frame(&FromAgent::Hello { agent: 2, pid: 11 }),
            &mut out,
        );
        assert_eq!(w.stats().agent_restarts_seen, 0);
        w.expect_agent(11);
        w.on_agent_frame(
            &agent_frame(&FromAgent::Hello { agent: 2, pid: 11 }),
            &mut out,
        );
        assert_eq!(w.stats().agent_restarts_seen, 1);
        w.poll(4, 7000, &mut out);
        assert_eq!(
            frames(&out),
            vec![ToAgent::Step {
                step: 4,
                visit: Some(Visit::Start {
                    pose_var: 0.0,
                    node: 3,
                    value: None
                }),
                batch: vec![]
            }]
        );
        assert!(!w.stop_frame().is_empty());
    }

    #[test]
    fn a_step_left_unanswered_by_a_dead_agent_goes_to_its_successor_as_a_start() {
        let g = embedded::load("lobby").unwrap().graph;
        let mut w = WorldLink::new(&g, 2, RUN);
        let mut out = Vec::new();
        let hello = |pid| agent_frame(&FromAgent::Hello { agent: 2, pid });
        w.on_agent_frame(&hello(10), &mut out);
        w.on_observations(&arrival(4, Some(-50.0)), &mut out);
        w.poll(1, 0, &mut out);
        w.on_agent_frame(&reply(1, 6), &mut out);
        w.on_observations(&arrival(6, Some(-40.0)), &mut out);
        w.poll(2, 100, &mut out);
        assert!(w.agent_started());
        assert_eq!(w.backlog(), 1, "the arrival at 6 is outstanding");
        // The agent dies unanswered; its successor greets: it gets that arrival as its start.
        w.on_agent_frame(&hello(11), &mut out);
        assert!(!w.agent_started());
        assert_eq!(w.backlog(), 1, "queued again, not lost");
        out.clear();
        w.poll(3, 200, &mut out);
        let start = Visit::Start {
            node: 6,
            value: Some(-40.0),
            pose_var: 0.0,
        };
        assert_eq!(
            frames(&out),
            vec![ToAgent::Step {
                step: 3,
                visit: Some(start),
                batch: vec![]
            }]
        );
        // The old process's late reply for step 2 answers nothing.
        out.clear();
        w.on_agent_frame(&reply(2, 9), &mut out);
        assert!(goals(&out).is_empty());
        w.on_agent_frame(&reply(3, 1), &mut out);
        assert_eq!(goals(&out), vec![1]);
        assert_eq!((w.backlog(), w.stats().agent_restarts_seen), (0, 1));
    }
}
