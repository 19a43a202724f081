//! Progress on a stderr that is not a terminal (a log file, a pipe, a Slurm job): plain lines
//! every `SWARMRANK_PROGRESS_EVERY` seconds, no ANSI escape byte in them or in the log lines
//! around them, and not one output file changed by them.

use std::path::Path;
use std::process::{Command, Output};

const ESC: u8 = 0x1b;

/// `swarmrank ARGS` with stderr piped (so not a terminal) and the progress interval `every`.
fn swarmrank(args: &[&str], every: &str) -> Output {
    let out = Command::new(env!("CARGO_BIN_EXE_swarmrank"))
        .args(args)
        .env("SWARMRANK_PROGRESS_EVERY", every)
        .env_remove("NO_COLOR")
        .output()
        .expect("swarmrank starts");
    assert!(
        out.status.success(),
        "swarmrank {args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

fn stderr_lines(out: &Output) -> Vec<String> {
    assert!(
        !out.stderr.contains(&ESC),
        "an ANSI escape on a non-terminal stderr: {:?}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stderr.clone())
        .expect("utf-8")
        .lines()
        .map(str::to_string)
        .collect()
}

/// Every file under `dir` (a sweep's `parts/` too), by its path inside `dir`.
fn files_of(dir: &Path) -> Vec<(String, Vec<u8>)> {
    let mut files = Vec::new();
    let mut todo = vec![dir.to_path_buf()];
    while let Some(d) = todo.pop() {
        for e in std::fs::read_dir(&d).expect("result folder") {
            let path = e.expect("entry").path();
            if path.is_dir() {
                todo.push(path);
                continue;
            }
            let name = path
                .strip_prefix(dir)
                .expect("inside")
                .display()
                .to_string();
            files.push((name, std::fs::read(&path).expect("readable")));
        }
    }
    files.sort();
    files
}

#[test]
fn a_long_run_prints_plain_progress_lines_and_the_same_files_as_without() {
    let dir = tempfile::tempdir().expect("temp dir");
    let (with, without) = (dir.path().join("with"), dir.path().join("without"));
    let run = |out: &Path, every: &str| {
        let out = out.to_str().expect("utf-8 path");
        swarmrank(
            &[
                "run",
                "--steps",
                "20000",
                "--no-stop-at-consensus",
                "--seed",
                "5",
                "--no-picture",
                "--out",
                out,
            ],
            every,
        )
    };
    let lines = stderr_lines(&run(&with, "0.02"));
    let progress: Vec<&String> = lines.iter().filter(|l| l.starts_with("run: ")).collect();
    assert!(progress.len() >= 2, "progress lines: {lines:#?}");
    for l in &progress {
        assert!(
            l.contains("/20000 steps (") && l.contains(" steps/s, eta "),
            "{l}"
        );
    }
    assert!(
        progress.last().is_some_and(
            |l| l.starts_with("run: 20000/20000 steps (100 %)") && l.ends_with("(done)")
        ),
        "the last line says where it ended: {progress:#?}"
    );
    let quiet = stderr_lines(&run(&without, "off"));
    assert!(
        quiet.iter().all(|l| !l.starts_with("run: ")),
        "off prints none: {quiet:#?}"
    );
    assert_same_files(&with, &without);
}

/// `replay` shows its progress too, and a WARN log line on a non-terminal has no colour.
#[test]
fn replay_progress_and_warnings_are_plain_text() {
    let dir = tempfile::tempdir().expect("temp dir");
    let rec = dir.path().join("run.mcap");
    let rec = rec.to_str().expect("utf-8 path");
    let out = dir.path().join("run");
    swarmrank(
        &[
            "run",
            "--mcap",
            rec,
            "--no-picture",
            "--out",
            out.to_str().expect("utf-8 path"),
        ],
        "off",
    );
    let replay_out = dir.path().join("replay");
    let replayed = swarmrank(
        &[
            "replay",
            rec,
            // A simulated recording holds its own truth: this one is ignored with a WARN.
            "--truth",
            "ignored.csv",
            "--no-figure",
            "--out",
            replay_out.to_str().expect("utf-8 path"),
        ],
        "0.000001",
    );
    let lines = stderr_lines(&replayed);
    assert!(
        lines
            .iter()
            .any(|l| l.contains("WARN") && l.contains("--truth ignored")),
        "{lines:#?}"
    );
    let progress: Vec<&String> = lines
        .iter()
        .filter(|l| l.starts_with("replay ") && l.contains(" measurements ("))
        .collect();
    assert!(!progress.is_empty(), "{lines:#?}");
    assert!(
        progress.last().is_some_and(|l| l.ends_with("(done)")),
        "{progress:#?}"
    );
}

/// A sweep whose runs take long prints lines while its runs are in flight (not only when one
/// ends): runs done of the total, the steps of the runs in flight, steps/s and an ETA; and
/// its result files are the same as without progress. The interval is a microsecond, so
/// every worker's poll (each 1 024 steps) prints: the lines do not depend on the timing.
#[test]
fn a_sweep_prints_lines_while_its_runs_are_in_flight_and_the_same_files() {
    let dir = tempfile::tempdir().expect("temp dir");
    let exp = dir.path().join("long.toml");
    std::fs::write(
        &exp,
        "name = \"long\"\nruns = 2\n[base]\nmap = \"lobby\"\nagents = 4\nsteps = 5000\n\
         [base.consensus]\nstop_at_consensus = false\n[axes]\npatrol = [\"cgg\"]\n",
    )
    .expect("experiment");
    let sweep = |name: &str, every: &str| {
        let out = dir.path().join(name);
        let args = [
            "sweep",
            exp.to_str().expect("utf-8 path"),
            "--jobs",
            "1",
            "--out",
            out.to_str().expect("utf-8 path"),
        ];
        (stderr_lines(&swarmrank(&args, every)), out)
    };
    let (lines, with) = sweep("with", "0.000001");
    let progress: Vec<&String> = lines.iter().filter(|l| l.starts_with("sweep: ")).collect();
    // One worker, two runs of 5 000 steps: polls at 1 024 … 4 096 in each run.
    let first: Vec<&&String> = progress
        .iter()
        .filter(|l| l.starts_with("sweep: 0/2 runs (0 %)") && l.contains("1 in flight at "))
        .collect();
    let second: Vec<&&String> = progress
        .iter()
        .filter(|l| l.starts_with("sweep: 1/2 runs (50 %)") && l.contains("1 in flight at "))
        .collect();
    assert!(
        first.len() >= 4,
        "lines during the first run: {progress:#?}"
    );
    assert!(
        second.len() >= 4,
        "lines during the second run: {progress:#?}"
    );
    for l in first.iter().chain(&second) {
        assert!(l.contains(" steps/s, eta "), "{l}");
    }
    assert!(
        first
            .iter()
            .any(|l| l.ends_with("1 in flight at 4096 steps"))
            && second
                .iter()
                .any(|l| l.ends_with("1 in flight at 4096 steps")),
        "the steps in flight: {progress:#?}"
    );
    assert!(
        progress
            .last()
            .is_some_and(|l| l.starts_with("sweep: 2/2 runs (100 %)") && l.ends_with("(done)")),
        "{progress:#?}"
    );
    let (quiet, without) = sweep("without", "off");
    assert!(
        quiet.iter().all(|l| !l.starts_with("sweep: ")),
        "{quiet:#?}"
    );
    assert_same_files(&with, &without);
}

/// The folders hold the same files (`runs.csv` among them), byte for byte: progress lines
/// change no output.
fn assert_same_files(with: &Path, without: &Path) {
    let (a, b) = (files_of(with), files_of(without));
    assert!(a.iter().any(|(n, _)| n == "runs.csv"), "{:?}", a.len());
    assert_eq!(
        a.iter().map(|(n, _)| n).collect::<Vec<_>>(),
        b.iter().map(|(n, _)| n).collect::<Vec<_>>()
    );
    for ((name, x), (_, y)) in a.iter().zip(&b) {
        assert!(x == y, "{name} differs with progress lines");
    }
}
