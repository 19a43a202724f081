//! The short `--fault` syntax: one flag, one [`FaultSpec`].
//!
//! | flag | spec |
//! |---|---|
//! | `kill:K@T`, `restart:K@T` | kill / restart agent K at step T |
//! | `pause:K@T1..T2` | pause agent K over T1..T2 |
//! | `partition:0,1,2\|3,4@T1..T2` | groups separated by `\|` |
//! | `loss:P@T`, `range:M@T`, `range:global@T` | channel changes at T |
//! | `stuck:K=V@T1..T2`, `bias:K=B@T1..T2`, `noise:K=F@T1..T2`, `outliers:K=R@T1..T2[+sigmas:S]` | sensor faults (outliers: share R of readings off by ±S σ, default 4) |
//! | `random-kill:N@T1..T2`, `random-kill:N@T1..T2+restart:D` | N random kills |
//! | `random-pause:N@T1..T2+D` | N random pauses of D steps |
//!
//! Only the syntax is checked here; [`super::FaultPlan::resolve`] validates the values.
//!
//! The syntax is also written here ([`FaultSpec`]'s `Display`, [`FlagText`]), so what the
//! program prints about faults is what a user types, and parser and printer stay together.

use std::fmt;
use std::str::FromStr;

use super::spec::{
    AgentAt, AgentWindow, FaultSpec, LossSpec, PartitionSpec, RandomKillSpec, RandomPauseSpec,
    RangeSpec, SensorSpec,
};

/// Parses one `--fault` flag; the error quotes the flag and shows the expected form.
pub fn parse_fault_flag(s: &str) -> Result<FaultSpec, String> {
    let (kind, body) = s.split_once(':').ok_or_else(|| {
        format!(
            "fault flag \"{s}\": expected KIND:..., with KIND one of kill, restart, pause, \
             partition, loss, range, stuck, bias, noise, outliers, random-kill, random-pause"
        )
    })?;
    let usage = usage(kind).ok_or_else(|| {
        format!(
            "fault flag \"{s}\": unknown kind \"{kind}\" (expected kill, restart, pause, \
             partition, loss, range, stuck, bias, noise, outliers, random-kill or random-pause)"
        )
    })?;
    let fail = |what: &str| format!("fault flag \"{s}\": {what}; expected {usage}");
    parse_body(kind, body.trim()).map_err(|what| fail(&what))
}

/// The expected form of each kind, for messages.
fn usage(kind: &str) -> Option<&'static str> {
    Some(match kind {
        "kill" => "kill:AGENT@STEP, e.g. kill:3@500",
        "restart" => "restart:AGENT@STEP, e.g. restart:3@900",
        "pause" => "pause:AGENT@FROM..UNTIL, e.g. pause:2@100..400",
        "partition" => "partition:A,B,...|C,D,...@FROM..UNTIL, e.g. partition:0,1|2,3@100..200",
        "loss" => "loss:PROBABILITY@STEP, e.g. loss:0.5@300",
        "range" => "range:METRES@STEP or range:global@STEP, e.g. range:10@300",
        "stuck" => "stuck:AGENT=VALUE@FROM..UNTIL, e.g. stuck:1=0.9@0..500",
        "bias" => "bias:AGENT=OFFSET@FROM..UNTIL, e.g. bias:1=0.2@0..500",
        "noise" => "noise:AGENT=FACTOR@FROM..UNTIL, e.g. noise:1=3@0..500",
        "outliers" => {
            "outliers:AGENT=SHARE@FROM..UNTIL[+sigmas:S], e.g. outliers:1=0.1@0..500+sigmas:6"
        }
        "random-kill" => {
            "random-kill:COUNT@FROM..UNTIL[+restart:STEPS], e.g. random-kill:3@500..1500+restart:300"
        }
        "random-pause" => "random-pause:COUNT@FROM..UNTIL+STEPS, e.g. random-pause:2@100..900+200",
        _ => return None,
    })
}

fn parse_body(kind: &str, body: &str) -> Result<FaultSpec, String> {
    let (what, when) = body
        .split_once('@')
        .ok_or_else(|| "missing `@` before the step".to_string())?;
    Ok(match kind {
        "kill" | "restart" => {
            let a = AgentAt {
                agent: num(what, "agent")?,
                at: num(when, "step")?,
            };
            if kind == "kill" {
                FaultSpec::Kill(a)
            } else {
                FaultSpec::Restart(a)
            }
        }
        "pause" => {
            let (from, until) = window(when)?;
            FaultSpec::Pause(AgentWindow {
                agent: num(what, "agent")?,
                from,
                until,
            })
        }
        "partition" => {
            let (from, until) = window(when)?;
            let groups = what
                .split('|')
                .map(|g| g.split(',').map(|a| num(a, "agent")).collect())
                .collect::<Result<_, _>>()?;
            FaultSpec::Partition(PartitionSpec {
                groups,
                from,
                until,
            })
        }
        "loss" => FaultSpec::Loss(LossSpec {
            at: num(when, "step")?,
            value: num(what, "probability")?,
        }),
        "range" => FaultSpec::Range(RangeSpec {
            at: num(when, "step")?,
            range_m: match what.trim() {
                "global" => None,
                m => Some(num(m, "range in metres")?),
            },
        }),
        "stuck" | "bias" | "noise" | "outliers" => {
            let (agent, value) = what
                .split_once('=')
                .ok_or_else(|| "missing `=` between agent and value".to_string())?;
            let (win, sigmas) = match when.split_once('+') {
                Some((w, x)) if kind == "outliers" => (w, Some(x)),
                Some((_, x)) => return Err(format!("\"+{x}\" only goes with outliers")),
                None => (when, None),
            };
            let (from, until) = window(win)?;
            let value: f64 = num(value, "value")?;
            let outlier_sigmas = match sigmas {
                None => None,
                Some(x) => Some(num(
                    x.trim()
                        .strip_prefix("sigmas:")
                        .ok_or_else(|| format!("\"+{x}\" should be +sigmas:S"))?,
                    "outlier size in σ",
                )?),
            };
            FaultSpec::Sensor(SensorSpec {
                agent: num(agent, "agent")?,
                from,
                until,
                stuck: (kind == "stuck").then_some(value),
                bias: (kind == "bias").then_some(value),
                noise_factor: (kind == "noise").then_some(value),
                outliers: (kind == "outliers").then_some(value),
                outlier_sigmas,
            })
        }
        "random-kill" => {
            let (win, extra) = match when.split_once('+') {
                Some((w, x)) => (w, Some(x)),
                None => (when, None),
            };
            let (from, until) = window(win)?;
            let restart_after = match extra {
                None => None,
                Some(x) => Some(num(
                    x.trim()
                        .strip_prefix("restart:")
                        .ok_or_else(|| format!("\"+{x}\" should be +restart:STEPS"))?,
                    "restart delay",
                )?),
            };
            FaultSpec::RandomKill(RandomKillSpec {
                count: num(what, "count")?,
                from,
                until,
                restart_after,
            })
        }
        "random-pause" => {
            let (win, duration) = when
                .split_once('+')
                .ok_or_else(|| "missing `+STEPS` (the pause duration)".to_string())?;
            let (from, until) = window(win)?;
            FaultSpec::RandomPause(RandomPauseSpec {
                count: num(what, "count")?,
                from,
                until,
                duration: num(duration, "duration")?,
            })
        }
        _ => return Err(format!("unknown kind \"{kind}\"")),
    })
}

fn num<T: FromStr>(s: &str, what: &str) -> Result<T, String> {
    let s = s.trim();
    s.parse()
        .map_err(|_| format!("\"{s}\" is not a valid {what}"))
}

/// `FROM..UNTIL`.
fn window(s: &str) -> Result<(u64, u64), String> {
    let (from, until) = s
        .split_once("..")
        .ok_or_else(|| format!("\"{s}\" should be a step window FROM..UNTIL"))?;
    Ok((num(from, "step")?, num(until, "step")?))
}

/// A spec in the flag syntax, its window possibly left open: `pause:2@100..` says a pause that
/// began at step 100 and had not ended when the run did (a report's notation; not parsed).
pub struct FlagText<'a> {
    pub spec: &'a FaultSpec,
    /// The window's end is not known (the `until` of the spec is not written).
    pub open: bool,
}

/// The flag a user would type for this spec: `kill:1@80`, `pause:2@100..400`. A sensor spec
/// names its first distortion (stuck, bias, noise, outliers); a spec with none, which
/// [`super::FaultPlan::resolve`] refuses, is written `sensor:K@FROM..UNTIL`.
impl fmt::Display for FaultSpec {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        FlagText {
            spec: self,
            open: false,
        }
        .fmt(f)
    }
}

impl fmt::Display for FlagText<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let window = |f: &mut fmt::Formatter<'_>, from: u64, until: u64| {
            if self.open {
                write!(f, "{from}..")
            } else {
                write!(f, "{from}..{until}")
            }
        };
        match self.spec {
            FaultSpec::Kill(a) => write!(f, "kill:{}@{}", a.agent, a.at),
            FaultSpec::Restart(a) => write!(f, "restart:{}@{}", a.agent, a.at),
            FaultSpec::Pause(w) => {
                write!(f, "pause:{}@", w.agent)?;
                window(f, w.from, w.until)
            }
            FaultSpec::Partition(p) => {
                let groups: Vec<String> = p
                    .groups
                    .iter()
                    .map(|g| g.iter().map(usize::to_string).collect::<Vec<_>>().join(","))
                    .collect();
                write!(f, "partition:{}@", groups.join("|"))?;
                window(f, p.from, p.until)
            }
            FaultSpec::Loss(l) => write!(f, "loss:{}@{}", l.value, l.at),
            FaultSpec::Range(RangeSpec {
                at,
                range_m: Some(m),
            }) => write!(f, "range:{m}@{at}"),
            FaultSpec::Range(RangeSpec { at, range_m: None }) => write!(f, "range:global@{at}"),
            FaultSpec::Sensor(s) => {
                let kinds = [
                    ("stuck", s.stuck),
                    ("bias", s.bias),
                    ("noise", s.noise_factor),
                    ("outliers", s.outliers),
                ];
                match kinds.iter().find_map(|(k, v)| v.map(|v| (k, v))) {
                    Some((kind, value)) => write!(f, "{kind}:{}={value}@", s.agent)?,
                    None => write!(f, "sensor:{}@", s.agent)?,
                }
                window(f, s.from, s.until)?;
                match s.outlier_sigmas {
                    Some(k) if s.outliers.is_some() => write!(f, "+sigmas:{k}"),
                    _ => Ok(()),
                }
            }
            FaultSpec::RandomKill(r) => {
                write!(f, "random-kill:{}@", r.count)?;
                window(f, r.from, r.until)?;
                match r.restart_after {
                    Some(d) => write!(f, "+restart:{d}"),
                    None => Ok(()),
                }
            }
            FaultSpec::RandomPause(r) => {
                write!(f, "random-pause:{}@", r.count)?;
                window(f, r.from, r.until)?;
                write!(f, "+{}", r.duration)
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::faults::FaultPlan;

    /// One flag of every kind (and every optional part).
    const EVERY_KIND: [&str; 15] = [
        "kill:3@500",
        "restart:3@900",
        "pause:2@100..400",
        "partition:0,1|2,3@100..200",
        "partition:0|4,5,6@150..250",
        "loss:0.5@300",
        "range:10.5@300",
        "range:global@600",
        "stuck:1=0.9@0..500",
        "bias:4=-0.2@0..500",
        "noise:5=3@0..500",
        "outliers:6=0.1@0..500",
        "outliers:7=0.25@600..700+sigmas:6",
        "random-kill:2@200..400+restart:100",
        "random-pause:1@100..300+50",
    ];

    /// Printing a spec gives the flag it was parsed from, and parsing the print gives the
    /// same spec, hence the same plan.
    #[test]
    fn every_kind_prints_as_typed_and_parses_back_to_the_same_plan() {
        let mut more = EVERY_KIND.to_vec();
        more.push("random-kill:1@200..400");
        let specs: Vec<FaultSpec> = more
            .iter()
            .map(|f| parse_fault_flag(f).expect("parses"))
            .collect();
        for (flag, spec) in more.iter().zip(&specs) {
            assert_eq!(&spec.to_string(), flag);
            assert_eq!(
                &parse_fault_flag(&spec.to_string()).expect("reparses"),
                spec
            );
        }
        let reparsed: Vec<FaultSpec> = specs
            .iter()
            .map(|s| parse_fault_flag(&s.to_string()).expect("reparses"))
            .collect();
        let plan = FaultPlan::resolve(&specs, 16, 1000, 7).expect("resolves");
        assert!(!plan.is_empty());
        assert_eq!(FaultPlan::resolve(&reparsed, 16, 1000, 7), Ok(plan));
    }

    #[test]
    fn an_open_window_leaves_its_end_out() {
        let spec = parse_fault_flag("pause:2@100..400").expect("parses");
        let text = FlagText {
            spec: &spec,
            open: true,
        };
        assert_eq!(text.to_string(), "pause:2@100..");
    }

    #[test]
    fn outlier_size_only_goes_with_outliers() {
        let e = parse_fault_flag("bias:1=0.2@0..500+sigmas:6").expect_err("refused");
        assert!(e.contains("only goes with outliers"), "{e}");
        let e = parse_fault_flag("outliers:1=0.2@0..500+sigma:6").expect_err("refused");
        assert!(e.contains("+sigmas:S"), "{e}");
    }
}
