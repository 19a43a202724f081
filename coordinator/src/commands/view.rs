//! `swarmrank view FILE.mcap`: plays a recording in the live view.

use std::path::PathBuf;

use anyhow::{Context, Result};
use swarmrank_record::read_recording;

use super::run::Speed;
use crate::view::{ViewSession, ViewSettings, replay};

#[derive(clap::Args, Debug)]
pub struct ViewArgs {
    /// A recording made with `--mcap`.
    pub file: PathBuf,
    /// The page's port on 127.0.0.1 (0: any free port).
    #[arg(long, default_value_t = 8765)]
    pub port: u16,
    /// Steps per second to play at (`max`: at once); the page changes it.
    #[arg(long, value_name = "HZ|max", default_value = "20", value_parser = parse_speed)]
    pub speed: Speed,
    /// After the last frame, keep serving this many seconds (default: until Ctrl-C).
    #[arg(long, value_name = "SECONDS")]
    pub hold: Option<f64>,
}

fn parse_speed(s: &str) -> Result<Speed, String> {
    super::run::parse_speed(s)
}

pub fn run(args: ViewArgs) -> Result<()> {
    let rec = read_recording(&args.file)
        .with_context(|| format!("reading the recording {}", args.file.display()))?;
    let hold = match args.hold {
        Some(h) if h.is_finite() && h >= 0.0 => Some(std::time::Duration::from_secs_f64(h)),
        Some(h) => anyhow::bail!("--hold needs a number of seconds ≥ 0, got {h}"),
        None => None,
    };
    let session = ViewSession::start(ViewSettings {
        page_port: Some(args.port),
        foxglove_port: None,
        speed_hz: args.speed.0,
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
