//! [`TrialReader`]: loads a trial folder (or a folder of per-rover trial folders, merged) back
//! into memory, with errors naming file, line and field.

use std::path::{Path, PathBuf};

use super::csvread::{CsvTable, Row};
use super::error::TrialError;
use super::files;
use super::meta::{RowCounts, TrialMeta};
use super::rows::{ArrivalRow, MeasurementRow, PoseRow, RssiOrigin, RssiRow};

/// A loaded trial. Every table is sorted by `t_s` (stable).
#[derive(Debug, Clone, PartialEq)]
pub struct Trial {
    /// The folder it was loaded from.
    pub dir: PathBuf,
    pub meta: TrialMeta,
    pub rssi: Vec<RssiRow>,
    pub poses: Vec<PoseRow>,
    pub arrivals: Vec<ArrivalRow>,
    pub measurements: Vec<MeasurementRow>,
    /// The folders whose recorder never finished (their trial.toml has no `[counts]`: the
    /// rover stopped mid-trial), so their files hold only what was flushed. Empty for a
    /// finished trial.
    pub unfinished: Vec<PathBuf>,
}

impl Trial {
    /// A short name: `trial.toml`'s `name`, else the folder name.
    pub fn name(&self) -> String {
        if !self.meta.name.is_empty() {
            return self.meta.name.clone();
        }
        self.dir.file_name().map_or_else(
            || self.dir.display().to_string(),
            |n| n.to_string_lossy().into_owned(),
        )
    }

    /// `ground_truth.csv` in the folder, if there is one.
    pub fn ground_truth_path(&self) -> Option<PathBuf> {
        let p = self.dir.join(files::GROUND_TRUTH);
        p.is_file().then_some(p)
    }

    pub fn counts(&self) -> RowCounts {
        RowCounts {
            rssi: self.rssi.len() as u64,
            poses: self.poses.len() as u64,
            arrivals: self.arrivals.len() as u64,
            measurements: self.measurements.len() as u64,
        }
    }
}

/// Loading options.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct TrialReader {
    node_count: Option<usize>,
    measurements_only: bool,
}

fn read_text(path: &Path) -> Result<String, TrialError> {
    std::fs::read_to_string(path).map_err(|source| {
        if source.kind() == std::io::ErrorKind::NotFound {
            TrialError::Missing {
                file: path.to_owned(),
                what: "a trial folder needs trial.toml and measurements.csv",
            }
        } else {
            TrialError::Io {
                file: path.to_owned(),
                source,
            }
        }
    })
}

fn is_trial_folder(dir: &Path) -> bool {
    dir.join(files::META).is_file()
}

/// Sub-folders of `dir` that are trial folders, by name.
fn rover_folders(dir: &Path) -> Result<Vec<PathBuf>, TrialError> {
    let rd = std::fs::read_dir(dir).map_err(|source| TrialError::Io {
        file: dir.to_owned(),
        source,
    })?;
    let mut out = Vec::new();
    for e in rd {
        let e = e.map_err(|source| TrialError::Io {
            file: dir.to_owned(),
            source,
        })?;
        let p = e.path();
        if p.is_dir() && is_trial_folder(&p) {
            out.push(p);
        }
    }
    out.sort();
    Ok(out)
}

fn sort_by_time<T>(v: &mut [T], t: impl Fn(&T) -> f64) {
    v.sort_by(|a, b| t(a).total_cmp(&t(b)));
}

impl TrialReader {
    pub fn new() -> Self {
        TrialReader::default()
    }

    /// Reject node ids `>= n` (the map's node count).
    pub fn node_count(mut self, n: usize) -> Self {
        self.node_count = Some(n);
        self
    }

    /// Skip `rssi.csv` and `poses.csv` (the large files; replay needs neither).
    pub fn measurements_only(mut self, yes: bool) -> Self {
        self.measurements_only = yes;
        self
    }

    /// Reads `trial.toml` of a trial folder.
    pub fn read_meta(dir: &Path) -> Result<TrialMeta, TrialError> {
        let path = dir.join(files::META);
        let text = read_text(&path)?;
        TrialMeta::from_toml_str(&text, &path.display().to_string())
    }

    /// `trial.toml` of a trial folder, or the merged description of a folder of rover folders.
    pub fn read_meta_any(dir: &Path) -> Result<TrialMeta, TrialError> {
        if is_trial_folder(dir) {
            return Self::read_meta(dir);
        }
        let subs = rover_folders(dir)?;
        let metas = subs
            .iter()
            .map(|d| Self::read_meta(d))
            .collect::<Result<Vec<_>, _>>()?;
        merge_meta(dir, &subs, &metas)
    }

    /// Loads a trial folder.
    pub fn load(&self, dir: &Path) -> Result<Trial, TrialError> {
        let meta = Self::read_meta(dir)?;
        let table = |name: &str| -> Result<Option<CsvTable>, TrialError> {
            let path = dir.join(name);
            if !path.exists() && name != files::MEASUREMENTS {
                return Ok(None);
            }
            let text = read_text(&path)?;
            CsvTable::parse(&text, &path.display().to_string()).map(Some)
        };
        let robot = |row: &Row, c: usize| -> Result<u32, TrialError> {
            let r: u32 = row.uint(c, "robot", "a robot id")?;
            if !meta.robots.is_empty() && !meta.robots.contains(&r) {
                return Err(row.error(
                    "robot",
                    format!("robot {r} is not in trial.toml's robots {:?}", meta.robots),
                ));
            }
            Ok(r)
        };
        let nodes = self.node_count;

        let mut measurements = Vec::new();
        if let Some(t) = table(files::MEASUREMENTS)? {
            let (ct, cr, cn, cv) = (
                t.require("t_s")?,
                t.require("robot")?,
                t.require("node")?,
                t.require("value")?,
            );
            let (cs, cw0, cw1, cstep, cpose) = (
                t.col("samples"),
                t.col("window_start_s"),
                t.col("window_end_s"),
                t.col("step"),
                t.col("pose_var_m2"),
            );
            for (line, rec) in &t.rows {
                let row = t.row(*line, rec);
                let samples: Option<u32> = row.opt_uint(cs, "samples", "a number of readings")?;
                if samples == Some(0) {
                    return Err(row.error("samples", "a measurement averages at least 1 reading"));
                }
                let pose_var = row.opt_f64(cpose, "pose_var_m2")?;
                if pose_var.is_some_and(|v| !(v.is_finite() && v >= 0.0)) {
                    return Err(row.error(
                        "pose_var_m2",
                        "a pose variance is a finite number of m² >= 0",
                    ));
                }
                let w0 = row.opt_f64(cw0, "window_start_s")?;
                let w1 = row.opt_f64(cw1, "window_end_s")?;
                if let (Some(a), Some(b)) = (w0, w1)
                    && b < a
                {
                    return Err(row.error(
                        "window_end_s",
                        format!("the dwell window ends ({b}) before it starts ({a})"),
                    ));
                }
                measurements.push(MeasurementRow {
                    t_s: row.time(ct, "t_s")?,
                    step: row.opt_uint(cstep, "step", "a step")?,
                    robot: robot(&row, cr)?,
                    node: row.node(cn, "node", nodes)?,
                    value: row.reading(cv, "value")?,
                    samples,
                    window_start_s: w0,
                    window_end_s: w1,
                    pose_var,
                    line: *line,
                });
            }
        }
        let mut arrivals = Vec::new();
        if let Some(t) = table(files::ARRIVALS)? {
            let (ct, cr, cn) = (t.require("t_s")?, t.require("robot")?, t.require("node")?);
            for (line, rec) in &t.rows {
                let row = t.row(*line, rec);
                arrivals.push(ArrivalRow {
                    t_s: row.time(ct, "t_s")?,
                    robot: robot(&row, cr)?,
                    node: row.node(cn, "node", nodes)?,
                });
            }
        }
        let (mut rssi, mut poses) = (Vec::new(), Vec::new());
        if !self.measurements_only {
            if let Some(t) = table(files::RSSI)? {
                let (ct, cr, cv, cs) = (
                    t.require("t_s")?,
                    t.require("robot")?,
                    t.require("rssi_dbm")?,
                    t.require("source")?,
                );
                for (line, rec) in &t.rows {
                    let row = t.row(*line, rec);
                    let source: RssiOrigin = row
                        .raw(cs)
                        .parse()
                        .map_err(|e: String| row.error("source", e))?;
                    rssi.push(RssiRow {
                        t_s: row.time(ct, "t_s")?,
                        robot: robot(&row, cr)?,
                        rssi_dbm: row.reading(cv, "rssi_dbm")?,
                        source,
                    });
                }
            }
            if let Some(t) = table(files::POSES)? {
                let (ct, cr, cx, cy, cyaw) = (
                    t.require("t_s")?,
                    t.require("robot")?,
                    t.require("x_m")?,
                    t.require("y_m")?,
                    t.require("yaw")?,
                );
                for (line, rec) in &t.rows {
                    let row = t.row(*line, rec);
                    poses.push(PoseRow {
                        t_s: row.time(ct, "t_s")?,
                        robot: robot(&row, cr)?,
                        x_m: row.f64(cx, "x_m")?,
                        y_m: row.f64(cy, "y_m")?,
                        yaw: row.opt_f64(Some(cyaw), "yaw")?.unwrap_or(f64::NAN),
                    });
                }
            }
        }
        sort_by_time(&mut rssi, |r| r.t_s);
        sort_by_time(&mut poses, |r| r.t_s);
        sort_by_time(&mut arrivals, |r| r.t_s);
        sort_by_time(&mut measurements, |r| r.t_s);
        let mut trial = Trial {
            dir: dir.to_owned(),
            meta,
            rssi,
            poses,
            arrivals,
            measurements,
            unfinished: Vec::new(),
        };
        check_counts(&trial, !self.measurements_only)?;
        if trial.meta.counts.is_none() {
            trial.unfinished.push(dir.to_owned());
        }
        Ok(trial)
    }

    /// Loads a trial folder, or a folder whose sub-folders are the rovers' trial folders of one
    /// trial (merged onto the earliest start time; module docs).
    pub fn load_any(&self, dir: &Path) -> Result<Trial, TrialError> {
        if is_trial_folder(dir) {
            return self.load(dir);
        }
        let subs = rover_folders(dir)?;
        let trials = subs
            .iter()
            .map(|d| self.load(d))
            .collect::<Result<Vec<_>, _>>()?;
        let metas: Vec<TrialMeta> = trials.iter().map(|t| t.meta.clone()).collect();
        let meta = merge_meta(dir, &subs, &metas)?;
        let mut out = Trial {
            dir: dir.to_owned(),
            meta,
            rssi: Vec::new(),
            poses: Vec::new(),
            arrivals: Vec::new(),
            measurements: Vec::new(),
            unfinished: Vec::new(),
        };
        let start = out.meta.start_unix_ms;
        for t in trials {
            out.unfinished.extend(t.unfinished.iter().cloned());
            let shift = (t.meta.start_unix_ms - start) as f64 / 1000.0;
            out.rssi.extend(t.rssi.into_iter().map(|mut r| {
                r.t_s += shift;
                r
            }));
            out.poses.extend(t.poses.into_iter().map(|mut r| {
                r.t_s += shift;
                r
            }));
            out.arrivals.extend(t.arrivals.into_iter().map(|mut r| {
                r.t_s += shift;
                r
            }));
            out.measurements
                .extend(t.measurements.into_iter().map(|mut r| {
                    r.t_s += shift;
                    r.window_start_s = r.window_start_s.map(|w| w + shift);
                    r.window_end_s = r.window_end_s.map(|w| w + shift);
                    r
                }));
        }
        sort_by_time(&mut out.rssi, |r| r.t_s);
        sort_by_time(&mut out.poses, |r| r.t_s);
        sort_by_time(&mut out.arrivals, |r| r.t_s);
        sort_by_time(&mut out.measurements, |r| r.t_s);
        out.meta.counts = Some(out.counts());
        Ok(out)
    }
}

/// A finished trial (its recorder wrote `[counts]` last) must hold exactly the rows it
/// counted in every file it has: fewer means a file was cut short or edited, and the trial
/// would look whole. A trial without `[counts]` was cut short while recording and loads as
/// what it has; an optional file that is absent is not checked.
/// (`all`: the large files were read too, not only measurements and arrivals.)
fn check_counts(t: &Trial, all: bool) -> Result<(), TrialError> {
    let Some(want) = t.meta.counts else {
        return Ok(());
    };
    let have = t.counts();
    let mut files_rows = vec![
        (files::ARRIVALS, want.arrivals, have.arrivals),
        (files::MEASUREMENTS, want.measurements, have.measurements),
    ];
    if all {
        files_rows.push((files::RSSI, want.rssi, have.rssi));
        files_rows.push((files::POSES, want.poses, have.poses));
    }
    for (file, want, have) in files_rows {
        // Only measurements.csv is required: a file left out on purpose is not a short one.
        if want != have && t.dir.join(file).exists() {
            return Err(TrialError::Content {
                file: t.dir.join(file).display().to_string(),
                reason: format!(
                    "holds {have} rows, but trial.toml's [counts] says the recorder wrote {want}: \
                     the file was cut short or edited"
                ),
            });
        }
    }
    Ok(())
}

/// The description of several rover folders as one trial.
fn merge_meta(dir: &Path, subs: &[PathBuf], metas: &[TrialMeta]) -> Result<TrialMeta, TrialError> {
    let merge_err = |reason: String| TrialError::Merge {
        dir: dir.to_owned(),
        reason,
    };
    let Some(first) = metas.first() else {
        return Err(TrialError::Missing {
            file: dir.join(files::META),
            what: "neither a trial folder nor a folder of rover trial folders",
        });
    };
    let mut robots: Vec<(u32, &Path)> = Vec::new();
    for (m, d) in metas.iter().zip(subs) {
        if m.map != first.map {
            return Err(merge_err(format!(
                "{} records map `{}` but {} records `{}`",
                subs[0].display(),
                first.map,
                d.display(),
                m.map
            )));
        }
        if m.robots.is_empty() {
            return Err(merge_err(format!(
                "{}: trial.toml lists no robots; a rover folder must name its robot",
                d.display()
            )));
        }
        for &r in &m.robots {
            if let Some((_, other)) = robots.iter().find(|(q, _)| *q == r) {
                return Err(merge_err(format!(
                    "robot {r} is recorded in both {} and {}",
                    other.display(),
                    d.display()
                )));
            }
            robots.push((r, d));
        }
    }
    let start = metas.iter().map(|m| m.start_unix_ms).min().unwrap_or(0);
    let mut meta = TrialMeta::new(first.map.clone(), Vec::new(), start);
    meta.robots = robots.iter().map(|(r, _)| *r).collect();
    meta.robots.sort_unstable();
    meta.name = dir
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    meta.duration_s = metas
        .iter()
        .filter_map(|m| Some((m.start_unix_ms - start) as f64 / 1000.0 + m.duration_s?))
        .reduce(f64::max);
    meta.notes = format!(
        "merged from {}",
        subs.iter()
            .filter_map(|d| d.file_name().map(|n| n.to_string_lossy().into_owned()))
            .collect::<Vec<_>>()
            .join(", ")
    );
    Ok(meta)
}
