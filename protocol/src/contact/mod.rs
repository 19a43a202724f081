//! How a world contacts ONE agent process, written once, pure: no I/O, no clock (time is an
//! input, in the driver's own unit — steps for the world core, milliseconds for the rover
//! bridge). The world core (`sim-world/src/world_core`), the world process's hello gate and
//! the rover bridge's `world_link` use these types; what each does around them (the step
//! barrier, the bridge's queue of arrivals and its ticks) stays with its owner.
//!
//! * [`HelloGate`]: which incarnation of the agent process the world talks to. Nothing is sent
//!   before its `Hello` (a frame sent earlier could be lost, and a visit must not be); a
//!   `Hello` from a pid the supervisor did not start is refused; one from a new pid is a new
//!   incarnation (the process was restarted).
//! * [`VisitChannel`]: the agent's one unanswered visit, sent again every `resend_every` until
//!   a reply *for its step* comes (replies are matched by step; the agent host de-duplicates
//!   re-sent visits by step, so a re-send never records a measurement twice).
//! * [`FirstVisit`]: what the first visit of a new incarnation is.
//! * [`AgentContact`]: the three together, for a driver that owns one agent (the bridge).

use crate::frames::Visit;

#[cfg(test)]
mod tests;

/// What a `Hello` meant.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Hello {
    /// From a pid the supervisor did not start (a stale or foreign process): ignored.
    Refused,
    /// The process already greeted said it again (it repeats until the world speaks).
    Repeat,
    /// The first process of this agent.
    First,
    /// A process with a new pid: the agent was restarted.
    NewIncarnation,
}

/// Whether the world may send to the agent, and which process it is (module docs).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct HelloGate {
    /// The pid the supervisor started, if the driver knows it.
    expected: Option<u32>,
    /// The pid of the last accepted hello.
    pid: Option<u32>,
    open: bool,
}

impl HelloGate {
    /// The supervisor (re)started the agent as `pid`: only its hello counts from now on.
    pub fn expect(&mut self, pid: u32) {
        self.expected = Some(pid);
    }

    /// A hello from process `pid`.
    pub fn on_hello(&mut self, pid: u32) -> Hello {
        if self.expected.is_some_and(|e| e != pid) {
            return Hello::Refused;
        }
        self.open = true;
        match self.pid.replace(pid) {
            Some(p) if p == pid => Hello::Repeat,
            Some(_) => Hello::NewIncarnation,
            None => Hello::First,
        }
    }

    /// Whether the agent's process greeted (and is not known to be gone since).
    pub fn is_open(&self) -> bool {
        self.open
    }

    /// The process is gone or being replaced (killed, restart asked): nothing is sent until
    /// the next hello.
    pub fn close(&mut self) {
        self.open = false;
    }
}

/// A visit sent and not answered yet.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Unanswered {
    /// The step it was sent for (its reply names this step).
    pub step: u64,
    pub visit: Visit,
    /// When it was last sent, in the driver's unit.
    pub sent_at: u64,
}

/// The agent's one unanswered visit and its re-send schedule (module docs).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VisitChannel {
    resend_every: u64,
    unanswered: Option<Unanswered>,
}

impl VisitChannel {
    /// Re-sends every `resend_every` (driver's unit) until answered.
    pub fn new(resend_every: u64) -> VisitChannel {
        VisitChannel {
            resend_every,
            unanswered: None,
        }
    }

    /// `visit` of `step` went out at `now` and waits for its reply (it replaces any visit
    /// still unanswered: the agent is asked about the newer one).
    pub fn sent(&mut self, step: u64, visit: Visit, now: u64) {
        self.unanswered = Some(Unanswered {
            step,
            visit,
            sent_at: now,
        });
    }

    /// The unanswered visit if it is due again at `now`; its schedule restarts from `now`
    /// (the caller sends it).
    pub fn due(&mut self, now: u64) -> Option<Unanswered> {
        let u = self.unanswered.as_mut()?;
        if now.saturating_sub(u.sent_at) < self.resend_every {
            return None;
        }
        u.sent_at = now;
        Some(*u)
    }

    /// A reply for `step`: the visit it answers, if that is the unanswered one (a reply for
    /// another step is not this visit's answer).
    pub fn answer(&mut self, step: u64) -> Option<Unanswered> {
        match self.unanswered {
            Some(u) if u.step == step => self.unanswered.take(),
            _ => None,
        }
    }

    /// Nothing is owed any more (the process died, or it answered a newer visit).
    pub fn clear(&mut self) {
        self.unanswered = None;
    }

    /// Takes the unanswered visit back (to ask a new incarnation again).
    pub fn take(&mut self) -> Option<Unanswered> {
        self.unanswered.take()
    }

    pub fn unanswered(&self) -> Option<&Unanswered> {
        self.unanswered.as_ref()
    }

    /// When the unanswered visit is due again (`None`: nothing waits on the clock).
    pub fn next_resend(&self) -> Option<u64> {
        self.unanswered
            .map(|u| u.sent_at.saturating_add(self.resend_every))
    }
}

/// What the first visit of a new incarnation of the agent is.
///
/// Both drivers start an incarnation that has nothing to answer with `Start { node, value:
/// None }` at the node they name; they differ on an arrival, because their agents do:
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FirstVisit {
    /// An arrival is handed over as it is. The world core: its first incarnation got step 0's
    /// `Start`, and every later one is restored from its journal, so it can take an arrival.
    AsIs,
    /// An arrival becomes a `Start` carrying its value. The rover bridge: there is no step 0
    /// (the first arrival starts the agent), and an agent may run without a journal.
    Start,
}

impl FirstVisit {
    /// The first visit: `visit` under this rule, or (none) a `Start` at `node` measuring
    /// nothing.
    pub fn visit(self, visit: Option<Visit>, node: u32, pose_var: f64) -> Visit {
        match (self, visit) {
            (
                FirstVisit::Start,
                Some(Visit::Arrive {
                    node,
                    value,
                    pose_var,
                }),
            ) => Visit::Start {
                node,
                value: Some(value),
                pose_var,
            },
            (_, Some(v)) => v,
            (_, None) => Visit::Start {
                node,
                value: None,
                pose_var,
            },
        }
    }
}

/// One agent as a world that owns it alone sees it: its hello gate, its unanswered visit and
/// whether the current incarnation had its first visit.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AgentContact {
    gate: HelloGate,
    visits: VisitChannel,
    first: FirstVisit,
    /// The current incarnation got its first visit.
    started: bool,
}

impl AgentContact {
    pub fn new(resend_every: u64, first: FirstVisit) -> AgentContact {
        AgentContact {
            gate: HelloGate::default(),
            visits: VisitChannel::new(resend_every),
            first,
            started: false,
        }
    }

    /// The supervisor (re)started the agent as `pid` (see [`HelloGate::expect`]).
    pub fn expect(&mut self, pid: u32) {
        self.gate.expect(pid);
    }

    /// A hello from process `pid`. A first or new incarnation has not started: its first
    /// visit follows [`FirstVisit`]. The visit the old one left unanswered is in
    /// [`AgentContact::take_unanswered`] (it may have died before answering: ask again).
    pub fn on_hello(&mut self, pid: u32) -> Hello {
        let hello = self.gate.on_hello(pid);
        if matches!(hello, Hello::First | Hello::NewIncarnation) {
            self.started = false;
        }
        hello
    }

    /// Takes back the unanswered visit (for a new incarnation).
    pub fn take_unanswered(&mut self) -> Option<Visit> {
        self.visits.take().map(|u| u.visit)
    }

    /// Whether the agent greeted (frames may be sent).
    pub fn greeted(&self) -> bool {
        self.gate.is_open()
    }

    /// Whether the current incarnation got its first visit.
    pub fn started(&self) -> bool {
        self.started
    }

    /// Whether a visit waits for its reply.
    pub fn awaiting(&self) -> bool {
        self.visits.unanswered().is_some()
    }

    /// The visit to send for `step` at `now` instead of `visit` (the first of an incarnation
    /// follows [`FirstVisit`]); it is unanswered from now on.
    pub fn send(&mut self, step: u64, visit: Visit, now: u64) -> Visit {
        let visit = if self.started {
            visit
        } else {
            self.started = true;
            let node = match visit {
                Visit::Start { node, .. } | Visit::Arrive { node, .. } => node,
            };
            self.first.visit(Some(visit), node, 0.0)
        };
        self.visits.sent(step, visit, now);
        visit
    }

    /// A `Start` at `node` measuring nothing, for an incarnation with nothing to answer.
    pub fn idle_start(&self, node: u32) -> Visit {
        self.first.visit(None, node, 0.0)
    }

    /// See [`VisitChannel::due`].
    pub fn due(&mut self, now: u64) -> Option<Unanswered> {
        self.visits.due(now)
    }

    /// See [`VisitChannel::answer`].
    pub fn answer(&mut self, step: u64) -> Option<Unanswered> {
        self.visits.answer(step)
    }
}
