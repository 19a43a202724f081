//! [`TrialRecorder`]: writes the four trial CSVs while the bridge runs. Pure apart from the
//! writers it is given ([`TrialSinks`], any `impl Write`); [`create_trial_folder`] opens them as
//! buffered files in a new trial folder and writes `trial.toml` first, so a trial cut short by a
//! crash or a flat battery still loads.
//!
//! The bridge calls [`TrialRecorder::reading`] for every RSSI reading of the serial link and
//! [`TrialRecorder::observation`] for every [`Observation`] of the arrival detector (position,
//! arrival, measurement). Times are the bridge's millisecond clock; `t0_ms` of
//! [`RecorderOptions`] is the clock value at `t_s = 0`.
//!
//! Writes go to buffers (64 KiB per file for [`create_trial_folder`]): no SD-card write per
//! reading. Call [`TrialRecorder::flush`] every few seconds (what a crash can lose) and
//! [`TrialRecorder::finish`] at the end.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use super::error::TrialError;
use super::files;
use super::meta::{RowCounts, TrialMeta};
use super::rows::RssiOrigin;
use crate::bridge::Observation;
use crate::serial::RssiReading;

/// The four CSV writers.
#[derive(Debug)]
pub struct TrialSinks<W> {
    pub rssi: W,
    pub poses: W,
    pub arrivals: W,
    pub measurements: W,
}

/// Recorder settings.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct RecorderOptions {
    /// The bridge clock (ms) at `t_s = 0`.
    pub t0_ms: u64,
    /// Write a `step` column in `measurements.csv` (stepped simulations only).
    pub steps: bool,
}

/// Writes trial rows (module docs).
#[derive(Debug)]
pub struct TrialRecorder<W: Write> {
    sinks: TrialSinks<W>,
    opts: RecorderOptions,
    counts: RowCounts,
    last_t_s: f64,
}

fn write_err(file: &str) -> impl Fn(std::io::Error) -> TrialError + '_ {
    move |e| TrialError::Write {
        file: file.to_owned(),
        reason: e.to_string(),
    }
}

/// Seconds since the trial start, ms resolution (may be negative for data before t0).
fn secs(t_ms: u64, t0_ms: u64) -> f64 {
    (t_ms as i128 - t0_ms as i128) as f64 / 1000.0
}

impl<W: Write> TrialRecorder<W> {
    /// Writes the headers.
    pub fn new(mut sinks: TrialSinks<W>, opts: RecorderOptions) -> Result<Self, TrialError> {
        writeln!(sinks.rssi, "t_s,robot,rssi_dbm,source").map_err(write_err(files::RSSI))?;
        writeln!(sinks.poses, "t_s,robot,x_m,y_m,yaw").map_err(write_err(files::POSES))?;
        writeln!(sinks.arrivals, "t_s,robot,node").map_err(write_err(files::ARRIVALS))?;
        let step = if opts.steps { "step," } else { "" };
        writeln!(
            sinks.measurements,
            "t_s,{step}robot,node,value,samples,window_start_s,window_end_s,pose_var_m2"
        )
        .map_err(write_err(files::MEASUREMENTS))?;
        Ok(TrialRecorder {
            sinks,
            opts,
            counts: RowCounts::default(),
            last_t_s: 0.0,
        })
    }

    pub fn counts(&self) -> RowCounts {
        self.counts
    }

    /// The latest `t_s` written so far (0 before any row).
    pub fn last_t_s(&self) -> f64 {
        self.last_t_s
    }

    fn seen(&mut self, t_s: f64) {
        if t_s > self.last_t_s {
            self.last_t_s = t_s;
        }
    }

    /// One raw RSSI reading (dBm) at `t_ms` on the bridge clock.
    pub fn rssi(
        &mut self,
        t_ms: u64,
        robot: u32,
        dbm: f64,
        source: RssiOrigin,
    ) -> Result<(), TrialError> {
        let t = secs(t_ms, self.opts.t0_ms);
        writeln!(self.sinks.rssi, "{t:.3},{robot},{dbm},{source}")
            .map_err(write_err(files::RSSI))?;
        self.counts.rssi += 1;
        self.seen(t);
        Ok(())
    }

    /// A reading of the serial link.
    pub fn reading(
        &mut self,
        robot: u32,
        r: &RssiReading,
        source: RssiOrigin,
    ) -> Result<(), TrialError> {
        self.rssi(r.t_ms, robot, f64::from(r.dbm), source)
    }

    /// A pose (map frame, m and rad).
    pub fn pose(
        &mut self,
        t_ms: u64,
        robot: u32,
        x: f64,
        y: f64,
        yaw: f64,
    ) -> Result<(), TrialError> {
        let t = secs(t_ms, self.opts.t0_ms);
        let yaw = if yaw.is_finite() {
            format!("{yaw:.5}")
        } else {
            String::new()
        };
        writeln!(self.sinks.poses, "{t:.3},{robot},{x:.4},{y:.4},{yaw}")
            .map_err(write_err(files::POSES))?;
        self.counts.poses += 1;
        self.seen(t);
        Ok(())
    }

    /// An arrival at `node`.
    pub fn arrival(&mut self, t_ms: u64, robot: u32, node: usize) -> Result<(), TrialError> {
        let t = secs(t_ms, self.opts.t0_ms);
        writeln!(self.sinks.arrivals, "{t:.3},{robot},{node}")
            .map_err(write_err(files::ARRIVALS))?;
        self.counts.arrivals += 1;
        self.seen(t);
        Ok(())
    }

    /// A measurement; `step` is written only when the recorder was made with `steps`.
    #[allow(clippy::too_many_arguments)]
    pub fn measurement(
        &mut self,
        t_ms: u64,
        step: Option<u64>,
        robot: u32,
        node: usize,
        value: f64,
        samples: usize,
        window_ms: (u64, u64),
        pose_var: f64,
    ) -> Result<(), TrialError> {
        let t = secs(t_ms, self.opts.t0_ms);
        let step = match (self.opts.steps, step) {
            (true, Some(s)) => format!("{s},"),
            (true, None) => ",".to_owned(),
            (false, _) => String::new(),
        };
        let (w0, w1) = (
            secs(window_ms.0, self.opts.t0_ms),
            secs(window_ms.1, self.opts.t0_ms),
        );
        writeln!(
            self.sinks.measurements,
            "{t:.3},{step}{robot},{node},{value},{samples},{w0:.3},{w1:.3},{pose_var}"
        )
        .map_err(write_err(files::MEASUREMENTS))?;
        self.counts.measurements += 1;
        self.seen(t);
        Ok(())
    }

    /// An observation of the arrival detector.
    pub fn observation(&mut self, robot: u32, obs: &Observation) -> Result<(), TrialError> {
        self.observation_at_step(robot, obs, None)
    }

    /// An observation, with the simulation step for a measurement.
    pub fn observation_at_step(
        &mut self,
        robot: u32,
        obs: &Observation,
        step: Option<u64>,
    ) -> Result<(), TrialError> {
        match *obs {
            Observation::Position { t_ms, x, y, yaw } => self.pose(t_ms, robot, x, y, yaw),
            Observation::Arrival { t_ms, node } => self.arrival(t_ms, robot, node),
            Observation::Measurement {
                t_ms,
                node,
                value,
                samples,
                window_start_ms,
                window_end_ms,
                pose_var,
            } => self.measurement(
                t_ms,
                step,
                robot,
                node,
                value,
                samples,
                (window_start_ms, window_end_ms),
                pose_var,
            ),
        }
    }

    pub fn flush(&mut self) -> Result<(), TrialError> {
        self.sinks.rssi.flush().map_err(write_err(files::RSSI))?;
        self.sinks.poses.flush().map_err(write_err(files::POSES))?;
        self.sinks
            .arrivals
            .flush()
            .map_err(write_err(files::ARRIVALS))?;
        self.sinks
            .measurements
            .flush()
            .map_err(write_err(files::MEASUREMENTS))
    }

    /// Flushes and hands back the writers.
    pub fn into_sinks(mut self) -> Result<TrialSinks<W>, TrialError> {
        self.flush()?;
        Ok(self.sinks)
    }
}

/// A recorder writing into a trial folder, and where `trial.toml` is.
#[derive(Debug)]
pub struct FolderRecorder {
    pub recorder: TrialRecorder<BufWriter<File>>,
    dir: PathBuf,
    meta: TrialMeta,
}

impl std::ops::Deref for FolderRecorder {
    type Target = TrialRecorder<BufWriter<File>>;
    fn deref(&self) -> &Self::Target {
        &self.recorder
    }
}

impl std::ops::DerefMut for FolderRecorder {
    fn deref_mut(&mut self) -> &mut Self::Target {
        &mut self.recorder
    }
}

fn write_meta(dir: &Path, meta: &TrialMeta) -> Result<(), TrialError> {
    let path = dir.join(files::META);
    let text = meta.to_toml_string()?;
    // Write then rename, so trial.toml is never half written.
    let tmp = dir.join(".trial.toml.tmp");
    std::fs::write(&tmp, text).map_err(|source| TrialError::Io {
        file: tmp.clone(),
        source,
    })?;
    std::fs::rename(&tmp, &path).map_err(|source| TrialError::Io { file: path, source })
}

impl FolderRecorder {
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    pub fn meta(&self) -> &TrialMeta {
        &self.meta
    }

    /// Flushes the CSVs and rewrites `trial.toml` with the duration and the row counts.
    pub fn finish(mut self) -> Result<TrialMeta, TrialError> {
        self.recorder.flush()?;
        self.meta.duration_s = Some(self.recorder.last_t_s().max(0.0));
        self.meta.counts = Some(self.recorder.counts());
        write_meta(&self.dir, &self.meta)?;
        Ok(self.meta)
    }
}

/// Creates `dir` (and parents), writes `trial.toml` and opens the four CSVs. Refuses a folder
/// that already holds a trial.
pub fn create_trial_folder(
    dir: &Path,
    meta: TrialMeta,
    opts: RecorderOptions,
) -> Result<FolderRecorder, TrialError> {
    std::fs::create_dir_all(dir).map_err(|source| TrialError::Io {
        file: dir.to_owned(),
        source,
    })?;
    let meta_path = dir.join(files::META);
    if meta_path.exists() {
        return Err(TrialError::Write {
            file: meta_path.display().to_string(),
            reason: "the folder already holds a trial; record into a new folder".into(),
        });
    }
    write_meta(dir, &meta)?;
    let open = |name: &str| -> Result<BufWriter<File>, TrialError> {
        let path = dir.join(name);
        File::create(&path)
            .map(|f| BufWriter::with_capacity(64 * 1024, f))
            .map_err(|source| TrialError::Io { file: path, source })
    };
    let sinks = TrialSinks {
        rssi: open(files::RSSI)?,
        poses: open(files::POSES)?,
        arrivals: open(files::ARRIVALS)?,
        measurements: open(files::MEASUREMENTS)?,
    };
    Ok(FolderRecorder {
        recorder: TrialRecorder::new(sinks, opts)?,
        dir: dir.to_owned(),
        meta,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sinks() -> TrialSinks<Vec<u8>> {
        TrialSinks {
            rssi: Vec::new(),
            poses: Vec::new(),
            arrivals: Vec::new(),
            measurements: Vec::new(),
        }
    }

    #[test]
    fn writes_rows_for_readings_and_observations() {
        let mut r = TrialRecorder::new(
            sinks(),
            RecorderOptions {
                t0_ms: 1000,
                steps: false,
            },
        )
        .unwrap();
        let reading = RssiReading {
            t_ms: 1250,
            dbm: -61,
            packet: 3,
        };
        r.reading(2, &reading, RssiOrigin::Db).unwrap();
        r.observation(
            2,
            &Observation::Position {
                t_ms: 1300,
                x: 1.5,
                y: -0.25,
                yaw: f64::NAN,
            },
        )
        .unwrap();
        r.observation(
            2,
            &Observation::Arrival {
                t_ms: 3300,
                node: 4,
            },
        )
        .unwrap();
        r.observation(
            2,
            &Observation::Measurement {
                t_ms: 3300,
                node: 4,
                value: -60.5,
                samples: 40,
                window_start_ms: 1300,
                window_end_ms: 3300,
                pose_var: 0.0,
            },
        )
        .unwrap();
        assert_eq!(r.counts().rssi, 1);
        assert_eq!(r.last_t_s(), 2.3);
        let s = r.into_sinks().unwrap();
        let text = |v: &Vec<u8>| String::from_utf8(v.clone()).unwrap();
        assert_eq!(text(&s.rssi), "t_s,robot,rssi_dbm,source\n0.250,2,-61,db\n");
        assert_eq!(
            text(&s.poses),
            "t_s,robot,x_m,y_m,yaw\n0.300,2,1.5000,-0.2500,\n"
        );
        assert_eq!(text(&s.arrivals), "t_s,robot,node\n2.300,2,4\n");
        assert_eq!(
            text(&s.measurements),
            "t_s,robot,node,value,samples,window_start_s,window_end_s,pose_var_m2\n2.300,2,4,-60.5,40,0.300,2.300,0\n"
        );
    }
}
