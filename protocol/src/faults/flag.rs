//! The short `--fault` syntax: one flag, one [`FaultSpec`].
//!
//! | flag | spec |
//! |---|---|
//! | `kill:K@T`, `restart:K@T` | kill / restart agent K at step T |
//! | `pause:K@T1..T2` | pause agent K over T1..T2 |
//! | `partition:0,1,2\|3,4@T1..T2` | groups separated by `\|` |
//! | `loss:P@T`, `range:M@T`, `range:global@T` | channel changes at T |
//! | `stuck:K=V@T1..T2`, `bias:K=B@T1..T2`, `noise:K=F@T1..T2`, `outliers:K=R@T1..T2` | sensor faults (outliers: share R of readings off by ±4σ) |
//! | `random-kill:N@T1..T2`, `random-kill:N@T1..T2+restart:D` | N random kills |
//! | `random-pause:N@T1..T2+D` | N random pauses of D steps |
//!
//! Only the syntax is checked here; [`super::FaultPlan::resolve`] validates the values.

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
        "outliers" => "outliers:AGENT=SHARE@FROM..UNTIL, e.g. outliers:1=0.1@0..500",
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
            let (from, until) = window(when)?;
            let value: f64 = num(value, "value")?;
            FaultSpec::Sensor(SensorSpec {
                agent: num(agent, "agent")?,
                from,
                until,
                stuck: (kind == "stuck").then_some(value),
                bias: (kind == "bias").then_some(value),
                noise_factor: (kind == "noise").then_some(value),
                outliers: (kind == "outliers").then_some(value),
                outlier_sigmas: None,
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
