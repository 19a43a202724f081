//! `swarmrank view FILE.mcap`: plays a recording in the live view.

use std::path::PathBuf;

use anyhow::{Context, Result};
use swarmrank_record::read_recording;

use super::run::Speed;
use crate::view::{ViewSession, ViewSettings, replay};

/// The flags are spelled as `run`'s and `launch`'s watching flags (`--view-port`,
/// `--view-speed`, `--view-hold`); the short `--port`, `--speed` and `--hold` of earlier
/// versions still work (hidden aliases).
#[derive(clap::Args, Debug)]
pub struct ViewArgs {
    /// A recording made with `--mcap`.
    pub file: PathBuf,
    /// The page's port on 127.0.0.1 (0: any free port).
    #[arg(long, alias = "port", value_name = "PORT", default_value_t = 8765)]
    pub view_port: u16,
    /// Steps per second to play at (`max`: at once); the page changes it.
    #[arg(long, alias = "speed", value_name = "HZ|max", default_value = "20", value_parser = parse_speed)]
    pub view_speed: Speed,
    /// After the last frame, keep serving this many seconds (default: until Ctrl-C).
    #[arg(long, alias = "hold", value_name = "SECONDS")]
    pub view_hold: Option<f64>,
}

fn parse_speed(s: &str) -> Result<Speed, String> {
    super::run::parse_speed(s)
}

pub fn run(args: ViewArgs) -> Result<()> {
    let rec = read_recording(&args.file)
        .with_context(|| format!("reading the recording {}", args.file.display()))?;
    let hold = match args.view_hold {
        Some(h) if h.is_finite() && h >= 0.0 => Some(std::time::Duration::from_secs_f64(h)),
        Some(h) => anyhow::bail!("--view-hold needs a number of seconds ≥ 0, got {h}"),
        None => None,
    };
    let session = ViewSession::start(ViewSettings {
        page_port: Some(args.view_port),
        foxglove_port: None,
        speed_hz: args.view_speed.0,
        hold,
    })?;
    println!(
        "{}: {} · {} robots · {} frames",
        args.file.display(),
        rec.scene.map,
        rec.scene.robots,
        rec.frames.len()
    );
    replay::play(&rec, &session.hub);
    session.hold();
    Ok(())
}

#[cfg(test)]
mod tests {
    use crate::cli::{Cli, Command};
    use clap::Parser;

    fn view(args: &[&str]) -> super::ViewArgs {
        let argv = ["swarmrank", "view", "run.mcap"].iter().chain(args);
        match Cli::try_parse_from(argv).expect("parses").command {
            Command::View(v) => v,
            other => panic!("not view: {other:?}"),
        }
    }

    #[test]
    fn the_watching_spelling_and_the_old_one_both_parse() {
        for flags in [
            [
                "--view-port",
                "9001",
                "--view-speed",
                "max",
                "--view-hold",
                "2.5",
            ],
            ["--port", "9001", "--speed", "max", "--hold", "2.5"],
        ] {
            let v = view(&flags);
            assert_eq!(v.view_port, 9001, "{flags:?}");
            assert_eq!(v.view_speed.0, None, "{flags:?}");
            assert_eq!(v.view_hold, Some(2.5), "{flags:?}");
        }
        let v = view(&[]);
        assert_eq!(
            (v.view_port, v.view_speed.0, v.view_hold),
            (8765, Some(20.0), None)
        );
    }
}
