//! [`FaultPlan`]: the specs of a run resolved into a validated timeline of [`FaultEvent`]s.
//!
//! # Semantics
//! The events of step T take effect at the beginning of step T, before that step's message
//! deliveries and movement. Step 0 is the start (placement and start measurements): only a
//! sensor fault may begin there (`from = 0`); every other event lies in `1..=steps`, and every
//! window ends within the run (`until <= steps`), so a paused process is always continued and
//! every fault but an unrestarted kill is over by the last step.
//!
//! Events are sorted by step; events of one step keep spec order (and, within a spec, the
//! order it generates them in), so at a shared step an earlier `[[faults]]` entry acts first:
//! list a fault that ends at T before one that starts at T on the same agent.
//!
//! # Consistency rules
//! Checked on the timeline, in that order: a kill needs a live, unpaused agent (kill a paused
//! process after its pause: the pause's continue would otherwise hit a dead process); a restart
//! needs a dead agent; a pause needs a live, unpaused agent (so pauses of one agent never
//! overlap); sensor faults of one agent never overlap. Partitions may overlap (each blocks on
//! its own).
//!
//! # Random families
//! `random-kill` and `random-pause` draw from the agents that no kill, restart or pause spec
//! names and that no earlier random spec drew, so they can never conflict with another fault;
//! one generator, `rng_for(seed, Stream::Faults)`, serves them all in spec order (per spec the
//! agents first, then their steps; the `random` module has the details). A drawn window must
//! fit the run: the latest possible start `until - 1` plus `restart_after` (or `duration`)
//! must be at most `steps`.

use std::collections::BTreeSet;

use serde::{Deserialize, Serialize};
use swarmrank_agent::rng::{Stream, rng_for};

use super::action::{FaultAction, FaultEvent, SensorFault};
use super::random::{pick_agents, pick_step};
use super::spec::{DEFAULT_OUTLIER_SIGMAS, FaultSpec, PartitionSpec, SensorSpec};

/// A resolved, validated fault timeline.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct FaultPlan {
    events: Vec<FaultEvent>,
}

impl FaultPlan {
    /// The plan of a run without faults.
    pub fn empty() -> FaultPlan {
        FaultPlan::default()
    }

    /// Resolves `specs` for a team of `agents` over `steps` steps; random families draw from
    /// `rng_for(seed, Stream::Faults)`. Errors name the entry (`faults[i]`) and the field.
    pub fn resolve(
        specs: &[FaultSpec],
        agents: usize,
        steps: u64,
        seed: u64,
    ) -> Result<FaultPlan, String> {
        let bounds = Bounds { agents, steps };
        // Agents the explicit process faults name: random families leave them alone.
        let mut taken: BTreeSet<usize> = specs
            .iter()
            .filter_map(|s| match s {
                FaultSpec::Kill(a) | FaultSpec::Restart(a) => Some(a.agent),
                FaultSpec::Pause(w) => Some(w.agent),
                _ => None,
            })
            .collect();
        let mut rng = rng_for(seed, Stream::Faults);
        let mut events = Vec::new();
        for (i, spec) in specs.iter().enumerate() {
            let mut push = |step: u64, action: FaultAction| {
                events.push(FaultEvent {
                    step,
                    action,
                    spec: i,
                })
            };
            match spec {
                FaultSpec::Kill(a) => {
                    bounds.agent(i, a.agent)?;
                    bounds.at(i, a.at)?;
                    push(a.at, FaultAction::Kill { agent: a.agent });
                }
                FaultSpec::Restart(a) => {
                    bounds.agent(i, a.agent)?;
                    bounds.at(i, a.at)?;
                    push(a.at, FaultAction::Restart { agent: a.agent });
                }
                FaultSpec::Pause(w) => {
                    bounds.agent(i, w.agent)?;
                    bounds.window(i, w.from, w.until, 1)?;
                    push(w.from, FaultAction::Pause { agent: w.agent });
                    push(w.until, FaultAction::Resume { agent: w.agent });
                }
                FaultSpec::Partition(p) => {
                    check_groups(i, p, agents)?;
                    bounds.window(i, p.from, p.until, 1)?;
                    let id = i as u32;
                    push(
                        p.from,
                        FaultAction::PartitionStart {
                            id,
                            groups: p.groups.clone(),
                        },
                    );
                    push(p.until, FaultAction::PartitionHeal { id });
                }
                FaultSpec::Loss(l) => {
                    bounds.at(i, l.at)?;
                    if !(0.0..=1.0).contains(&l.value) {
                        return Err(format!(
                            "faults[{i}]: loss `value` must be a probability in [0, 1], got {}",
                            l.value
                        ));
                    }
                    push(l.at, FaultAction::SetLoss { loss: l.value });
                }
                FaultSpec::Range(r) => {
                    bounds.at(i, r.at)?;
                    if let Some(m) = r.range_m
                        && !(m.is_finite() && m > 0.0)
                    {
                        return Err(format!(
                            "faults[{i}]: range `value` must be a positive number of metres \
                             or \"global\", got {m}"
                        ));
                    }
                    push(r.at, FaultAction::SetRange { range_m: r.range_m });
                }
                FaultSpec::Sensor(s) => {
                    bounds.agent(i, s.agent)?;
                    bounds.window(i, s.from, s.until, 0)?;
                    let fault = sensor_fault(i, s)?;
                    push(
                        s.from,
                        FaultAction::SensorFault {
                            agent: s.agent,
                            fault,
                        },
                    );
                    push(s.until, FaultAction::SensorClear { agent: s.agent });
                }
                FaultSpec::RandomKill(r) => {
                    bounds.window(i, r.from, r.until, 1)?;
                    if r.restart_after == Some(0) {
                        return Err(format!("faults[{i}]: `restart_after` must be at least 1"));
                    }
                    bounds.fits(i, r.until, r.restart_after.unwrap_or(0), "restart_after")?;
                    let pool = available(i, r.count, agents, &taken)?;
                    let drawn = pick_agents(&mut rng, &pool, r.count);
                    for &agent in &drawn {
                        let at = pick_step(&mut rng, r.from, r.until);
                        push(at, FaultAction::Kill { agent });
                        if let Some(d) = r.restart_after {
                            push(at + d, FaultAction::Restart { agent });
                        }
                    }
                    taken.extend(drawn);
                }
                FaultSpec::RandomPause(r) => {
                    bounds.window(i, r.from, r.until, 1)?;
                    if r.duration == 0 {
                        return Err(format!("faults[{i}]: `duration` must be at least 1"));
                    }
                    bounds.fits(i, r.until, r.duration, "duration")?;
                    let pool = available(i, r.count, agents, &taken)?;
                    let drawn = pick_agents(&mut rng, &pool, r.count);
                    for &agent in &drawn {
                        let at = pick_step(&mut rng, r.from, r.until);
                        push(at, FaultAction::Pause { agent });
                        push(at + r.duration, FaultAction::Resume { agent });
                    }
                    taken.extend(drawn);
                }
            }
        }
        // Stable: ties keep spec order, and within a spec the order it pushed them in.
        events.sort_by_key(|e| e.step);
        check_timeline(&events, agents)?;
        Ok(FaultPlan { events })
    }

    /// Every event, sorted by step.
    pub fn events(&self) -> &[FaultEvent] {
        &self.events
    }

    /// The events of exactly `step`, in the order to apply them.
    pub fn at(&self, step: u64) -> &[FaultEvent] {
        let lo = self.events.partition_point(|e| e.step < step);
        let hi = self.events.partition_point(|e| e.step <= step);
        &self.events[lo..hi]
    }

    pub fn is_empty(&self) -> bool {
        self.events.is_empty()
    }

    /// Whether, once the events up to and including `step` took effect, no agent is dead and
    /// no pause, partition or sensor fault holds (channel loss and range changes do not count).
    pub fn heals_by(&self, step: u64) -> bool {
        let mut s = Status::default();
        for e in self.events.iter().take_while(|e| e.step <= step) {
            s.apply(&e.action);
        }
        s.dead.is_empty() && s.paused.is_empty() && s.partitions.is_empty() && s.sensor.is_empty()
    }

    /// Agents dead after the last event, ascending.
    pub fn dead_at_end(&self) -> Vec<usize> {
        let mut s = Status::default();
        for e in &self.events {
            s.apply(&e.action);
        }
        s.dead.into_iter().collect()
    }
}

/// What holds after a prefix of a timeline.
#[derive(Default)]
struct Status {
    dead: BTreeSet<usize>,
    paused: BTreeSet<usize>,
    partitions: BTreeSet<u32>,
    sensor: BTreeSet<usize>,
}

impl Status {
    fn apply(&mut self, a: &FaultAction) {
        match *a {
            FaultAction::Kill { agent } => {
                self.dead.insert(agent);
            }
            FaultAction::Restart { agent } => {
                self.dead.remove(&agent);
            }
            FaultAction::Pause { agent } => {
                self.paused.insert(agent);
            }
            FaultAction::Resume { agent } => {
                self.paused.remove(&agent);
            }
            FaultAction::PartitionStart { id, .. } => {
                self.partitions.insert(id);
            }
            FaultAction::PartitionHeal { id } => {
                self.partitions.remove(&id);
            }
            FaultAction::SensorFault { agent, .. } => {
                self.sensor.insert(agent);
            }
            FaultAction::SensorClear { agent } => {
                self.sensor.remove(&agent);
            }
            FaultAction::SetLoss { .. } | FaultAction::SetRange { .. } => {}
        }
    }
}

struct Bounds {
    agents: usize,
    steps: u64,
}

impl Bounds {
    fn agent(&self, i: usize, agent: usize) -> Result<(), String> {
        if agent >= self.agents {
            return Err(format!(
                "faults[{i}]: agent {agent} is outside a team of {} (`agent` must be below {})",
                self.agents, self.agents
            ));
        }
        Ok(())
    }

    fn at(&self, i: usize, at: u64) -> Result<(), String> {
        if at == 0 || at > self.steps {
            return Err(format!(
                "faults[{i}]: `at` must be a step in 1..={} (step 0 is the start), got {at}",
                self.steps
            ));
        }
        Ok(())
    }

    /// `from..until` with `first <= from < until <= steps`.
    fn window(&self, i: usize, from: u64, until: u64, first: u64) -> Result<(), String> {
        if from < first {
            return Err(format!(
                "faults[{i}]: `from` must be at least {first} (step 0 is the start), got {from}"
            ));
        }
        if until <= from {
            return Err(format!(
                "faults[{i}]: `until` ({until}) must be after `from` ({from})"
            ));
        }
        if until > self.steps {
            return Err(format!(
                "faults[{i}]: `until` ({until}) is after the run's last step {}",
                self.steps
            ));
        }
        Ok(())
    }

    /// A random window's latest start (`until - 1`) plus `length` stays within the run.
    fn fits(&self, i: usize, until: u64, length: u64, field: &str) -> Result<(), String> {
        let end = (until - 1).saturating_add(length);
        if end > self.steps {
            return Err(format!(
                "faults[{i}]: a fault drawn at step {} would end at step {end} (`{field}` = \
                 {length}), after the run's last step {}; lower `until` or `{field}`",
                until - 1,
                self.steps
            ));
        }
        Ok(())
    }
}

/// The agents a random spec may draw from, ascending; errors if fewer than `count`.
fn available(
    i: usize,
    count: usize,
    agents: usize,
    taken: &BTreeSet<usize>,
) -> Result<Vec<usize>, String> {
    if count == 0 {
        return Err(format!("faults[{i}]: `count` must be at least 1"));
    }
    let pool: Vec<usize> = (0..agents).filter(|a| !taken.contains(a)).collect();
    if count > pool.len() {
        return Err(format!(
            "faults[{i}]: `count` = {count} but only {} of {agents} agents are available \
             (agents named by kill, restart or pause faults or drawn by earlier random faults \
             are excluded)",
            pool.len()
        ));
    }
    Ok(pool)
}

fn check_groups(i: usize, p: &PartitionSpec, agents: usize) -> Result<(), String> {
    let mut seen = BTreeSet::new();
    for &a in p.groups.iter().flatten() {
        if a >= agents {
            return Err(format!(
                "faults[{i}]: `groups` names agent {a}, outside a team of {agents}"
            ));
        }
        if !seen.insert(a) {
            return Err(format!(
                "faults[{i}]: `groups` lists agent {a} twice (groups must be disjoint)"
            ));
        }
    }
    Ok(())
}

/// The largest `stuck` value, `bias` and `noise_factor` of a sensor fault. The signal is a
/// severity in [0, 1] (or an RSSI near −60 dBm); a fault beyond 10⁶ of it would push the
/// readings towards [`swarmrank_agent::estimate::MAX_READING_MAGNITUDE`] (10⁹), past which
/// every robot refuses them: the run would lose them silently instead of showing a fault.
pub const MAX_SENSOR_FAULT_MAGNITUDE: f64 = 1e6;

fn sensor_fault(i: usize, s: &SensorSpec) -> Result<SensorFault, String> {
    let given: Vec<(&str, f64)> = [
        ("stuck", s.stuck),
        ("bias", s.bias),
        ("noise_factor", s.noise_factor),
        ("outliers", s.outliers),
    ]
    .into_iter()
    .filter_map(|(k, v)| v.map(|v| (k, v)))
    .collect();
    let [(key, v)] = given[..] else {
        return Err(format!(
            "faults[{i}]: a sensor fault takes exactly one of `stuck`, `bias`, \
             `noise_factor` and `outliers`, got {}",
            if given.is_empty() {
                "none".to_string()
            } else {
                given
                    .iter()
                    .map(|(k, _)| format!("`{k}`"))
                    .collect::<Vec<_>>()
                    .join(", ")
            }
        ));
    };
    if !v.is_finite() {
        return Err(format!("faults[{i}]: `{key}` must be finite, got {v}"));
    }
    if key != "outliers" && v.abs() > MAX_SENSOR_FAULT_MAGNITUDE {
        return Err(format!(
            "faults[{i}]: `{key}` = {v:e} is beyond ±{MAX_SENSOR_FAULT_MAGNITUDE:e} (its \
             readings would be refused as implausible by every robot, and lost)"
        ));
    }
    if s.outlier_sigmas.is_some() && key != "outliers" {
        return Err(format!(
            "faults[{i}]: `outlier_sigmas` goes with `outliers`, not `{key}`"
        ));
    }
    Ok(match key {
        "stuck" => SensorFault::Stuck(v),
        "bias" => SensorFault::Bias(v),
        "outliers" => {
            let sigmas = s.outlier_sigmas.unwrap_or(DEFAULT_OUTLIER_SIGMAS);
            if !(v > 0.0 && v <= 1.0) {
                return Err(format!(
                    "faults[{i}]: `outliers` is a share of readings in (0, 1], got {}",
                    swarmrank_agent::error_text::number(v)
                ));
            }
            if !(sigmas.is_finite() && sigmas > 0.0) {
                return Err(format!(
                    "faults[{i}]: `outlier_sigmas` must be a positive number, got {}",
                    swarmrank_agent::error_text::number(sigmas)
                ));
            }
            SensorFault::Outliers { rate: v, sigmas }
        }
        _ if v > 0.0 => SensorFault::NoiseFactor(v),
        _ => {
            return Err(format!(
                "faults[{i}]: `noise_factor` must be positive, got {v}"
            ));
        }
    })
}

/// Walks the sorted timeline and refuses the inconsistent sequences of the module header.
fn check_timeline(events: &[FaultEvent], agents: usize) -> Result<(), String> {
    // Per agent: the spec that killed / paused it / broke its sensor, if that holds now.
    let mut dead: Vec<Option<usize>> = vec![None; agents];
    let mut paused: Vec<Option<usize>> = vec![None; agents];
    let mut sensor: Vec<Option<usize>> = vec![None; agents];
    for e in events {
        let (i, t) = (e.spec, e.step);
        match e.action {
            FaultAction::Kill { agent } => {
                if let Some(j) = dead[agent] {
                    return Err(format!(
                        "faults[{i}]: kill of agent {agent} at step {t}, but it is already \
                         dead (killed by faults[{j}])"
                    ));
                }
                if let Some(j) = paused[agent] {
                    return Err(format!(
                        "faults[{i}]: kill of agent {agent} at step {t} falls in its pause \
                         (faults[{j}]); kill it before or after the pause"
                    ));
                }
                dead[agent] = Some(i);
            }
            FaultAction::Restart { agent } => {
                if dead[agent].is_none() {
                    return Err(format!(
                        "faults[{i}]: restart of agent {agent} at step {t}, but it is alive \
                         then (a restart must follow a kill)"
                    ));
                }
                dead[agent] = None;
            }
            FaultAction::Pause { agent } => {
                if let Some(j) = dead[agent] {
                    return Err(format!(
                        "faults[{i}]: pause of agent {agent} at step {t}, but it is dead then \
                         (killed by faults[{j}])"
                    ));
                }
                if let Some(j) = paused[agent] {
                    return Err(format!(
                        "faults[{i}]: pause of agent {agent} at step {t} overlaps its pause \
                         of faults[{j}]"
                    ));
                }
                paused[agent] = Some(i);
            }
            FaultAction::Resume { agent } => paused[agent] = None,
            FaultAction::SensorFault { agent, .. } => {
                if let Some(j) = sensor[agent] {
                    return Err(format!(
                        "faults[{i}]: sensor fault of agent {agent} at step {t} overlaps its \
                         sensor fault of faults[{j}]"
                    ));
                }
                sensor[agent] = Some(i);
            }
            FaultAction::SensorClear { agent } => sensor[agent] = None,
            FaultAction::PartitionStart { .. }
            | FaultAction::PartitionHeal { .. }
            | FaultAction::SetLoss { .. }
            | FaultAction::SetRange { .. } => {}
        }
    }
    Ok(())
}
