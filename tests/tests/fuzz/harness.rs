//! Runs one fuzz target as a proptest run whose case count scales with an environment variable,
//! and reports how many times the target ran.

use std::cell::Cell;

thread_local! {
    static ACCEPTED: Cell<u64> = const { Cell::new(0) };
}

/// Counts a case whose input the target accepted (parsed, decoded, merged): the report shows
/// how deep the generators get, not only how many cases ran.
pub fn accepted() {
    ACCEPTED.with(|a| a.set(a.get() + 1));
}
use std::fmt::Debug;
use std::time::Instant;

use proptest::strategy::Strategy;
use proptest::test_runner::{Config, RngSeed, TestCaseError, TestRunner};

/// Cases per target; the default keeps the normal test suite fast.
pub const CASES_VAR: &str = "SWARMRANK_FUZZ_CASES";
/// The generator seed: a number replays a run, `clock` draws one from the clock (long
/// exploratory runs); unset, [`FIXED_SEED`], so the normal test suite and CI are repeatable.
pub const SEED_VAR: &str = "SWARMRANK_FUZZ_SEED";
/// The seed when none is asked for.
pub const FIXED_SEED: u64 = 0x5eed_2026_1217;

fn clock_seed() -> u64 {
    let t = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap_or_default();
    t.as_nanos() as u64 ^ u64::from(std::process::id())
}

fn seed_from_env() -> u64 {
    match std::env::var(SEED_VAR) {
        Ok(v) if v.trim() == "clock" => clock_seed(),
        Ok(_) => env_u64(SEED_VAR).unwrap_or(FIXED_SEED),
        Err(_) => FIXED_SEED,
    }
}

fn env_u64(var: &str) -> Option<u64> {
    let v = std::env::var(var).ok()?;
    match v.trim().replace('_', "").parse() {
        Ok(n) => Some(n),
        Err(_) => panic!("{var}={v:?} is not a whole number"),
    }
}

/// Runs `check` on `cases` inputs from `strategy` (`default_cases` unless `SWARMRANK_FUZZ_CASES`
/// is set), then prints `fuzz-target <name>: <n> executions in <t> s, <k> accepted (seed <s>)`
/// on stderr —
/// the line `scripts/fuzz.sh` collects. Panics with the shrunk input on failure.
pub fn fuzz<S>(
    target: &str,
    default_cases: u32,
    strategy: S,
    check: impl Fn(S::Value) -> Result<(), TestCaseError>,
) where
    S: Strategy,
    S::Value: Debug,
{
    let cases = env_u64(CASES_VAR).map_or(default_cases, |n| n.min(u64::from(u32::MAX)) as u32);
    let seed = seed_from_env();
    let config = Config {
        cases,
        failure_persistence: None,
        max_shrink_iters: 50_000,
        max_global_rejects: cases.saturating_mul(4).max(1024),
        rng_seed: RngSeed::Fixed(seed),
        ..Config::default()
    };
    let mut runner = TestRunner::new(config);
    let executions = Cell::new(0u64);
    ACCEPTED.with(|a| a.set(0));
    let start = Instant::now();
    let result = runner.run(&strategy, |v| {
        executions.set(executions.get() + 1);
        check(v)
    });
    eprintln!(
        "fuzz-target {target}: {} executions in {:.2} s, {} accepted (seed {seed})",
        executions.get(),
        start.elapsed().as_secs_f64(),
        ACCEPTED.with(Cell::get),
    );
    if let Err(e) = result {
        panic!("fuzz target {target} failed (replay with {SEED_VAR}={seed}): {e}");
    }
}
