//! The clients nobody here wrote (PyPI's `mcap` and `roslibpy`, npm's `@foxglove/ws-protocol`),
//! installed by scripts/install-test-deps.sh into `$SWARMRANK_TEST_DEPS` (default
//! `~/.cache/swarmrank/test-deps`): where they are, and what a test does without them. It is
//! skipped, saying so, except under CI, where a missing install step must fail.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

/// The test dependencies' folder, whether or not it exists.
fn dir() -> Option<PathBuf> {
    std::env::var_os("SWARMRANK_TEST_DEPS")
        .map(PathBuf::from)
        .or_else(|| {
            std::env::var_os("HOME").map(|h| Path::new(&h).join(".cache/swarmrank/test-deps"))
        })
}

/// `relative` below the test dependencies if `present` holds for it; otherwise `None` with a
/// `SKIPPED` line, or a panic under CI. `what` names the missing thing in both.
fn require(
    test: &str,
    what: &str,
    relative: &str,
    present: impl Fn(&Path) -> bool,
) -> Option<PathBuf> {
    match dir().map(|d| d.join(relative)).filter(|p| present(p)) {
        Some(p) => Some(p),
        None if std::env::var_os("CI").is_some() => {
            panic!("{test}: {what} is missing under CI; scripts/install-test-deps.sh installs it")
        }
        None => {
            eprintln!(
                "SKIPPED {test}: {what} is missing (scripts/install-test-deps.sh installs it; CI \
                 runs this test)"
            );
            None
        }
    }
}

/// The test venv's Python (it has `mcap` and `roslibpy`).
pub fn python_or_skip(test: &str) -> Option<PathBuf> {
    require(test, "the test venv", "venv/bin/python", Path::is_file)
}

/// The npm test packages' `node_modules`, when `node` runs too.
pub fn node_modules_or_skip(test: &str) -> Option<PathBuf> {
    let node_runs = || {
        Command::new("node")
            .arg("--version")
            .stdout(Stdio::null())
            .status()
            .is_ok_and(|s| s.success())
    };
    require(
        test,
        "node or the npm test packages",
        "node/node_modules",
        |m| m.join("@foxglove/ws-protocol/package.json").is_file() && node_runs(),
    )
}
