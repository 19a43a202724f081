//! Trial folders: recorded with the recorder, read back by the reader (round trip), merged from
//! per-rover folders, and malformed files reported with file, line and field.

use std::path::Path;

use swarmrank_hardware::bridge::{ArrivalDetector, ArrivalParams};
use swarmrank_hardware::trial::{
    RecorderOptions, RssiOrigin, TrialError, TrialMeta, TrialReader, create_trial_folder, files,
};

/// Records a short trial of `robot`: it drives from (0, 0) onto lobby node 0 and waits there,
/// readings at 20 Hz, poses at 10 Hz, through the real arrival detector.
fn record(dir: &Path, robot: u32, start_unix_ms: u64) -> TrialMeta {
    let graph = swarmrank_agent::map::embedded::load("lobby").unwrap().graph;
    let (nx, ny) = (graph.node(0).x, graph.node(0).y);
    let meta = TrialMeta::new("lobby", vec![robot], start_unix_ms);
    let mut rec = create_trial_folder(dir, meta, RecorderOptions::default()).unwrap();
    let mut det = ArrivalDetector::new(
        &graph,
        ArrivalParams {
            radius_m: 0.5,
            dwell_ms: 1000,
            leave_margin_m: 0.2,
        },
    )
    .unwrap();
    for k in 0..100u64 {
        let t_ms = k * 50;
        let dbm = -60 - (k % 3) as i16;
        rec.rssi(t_ms, robot, f64::from(dbm), RssiOrigin::Db)
            .unwrap();
        det.on_rssi(t_ms, dbm);
        if k % 2 == 0 {
            // 1 m away at t = 0, on the node from t = 1 s.
            let f = (1.0 - t_ms as f64 / 1000.0).max(0.0);
            for obs in det.on_pose(t_ms, nx + f, ny, 0.0) {
                rec.observation(robot, &obs).unwrap();
            }
        }
    }
    rec.finish().unwrap()
}

#[test]
fn recorded_folder_reads_back() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("trial");
    let meta = record(&dir, 2, 1_714_651_200_000);
    assert_eq!(meta.counts.unwrap().rssi, 100);
    assert_eq!(meta.duration_s, Some(4.95));
    let trial = TrialReader::new().node_count(14).load(&dir).unwrap();
    assert_eq!(trial.meta, meta);
    assert_eq!(trial.counts(), meta.counts.unwrap());
    assert_eq!(trial.rssi[3].t_s, 0.15);
    assert_eq!(trial.rssi[3].rssi_dbm, -60.0);
    assert_eq!(trial.poses.len(), 50);
    assert_eq!(trial.arrivals.len(), 1);
    assert_eq!(trial.arrivals[0].node, 0);
    let m = &trial.measurements[0];
    assert_eq!((m.robot, m.node, m.step), (2, 0, None));
    assert!(m.value <= -60.0 && m.value >= -62.0, "{m:?}");
    assert!(m.samples.unwrap() >= 20);
    assert_eq!(m.window_end_s, Some(m.t_s));
    // The measurement is the mean of the raw readings of its window.
    let w: Vec<f64> = trial
        .rssi
        .iter()
        .filter(|r| r.t_s >= m.window_start_s.unwrap() && r.t_s <= m.t_s)
        .map(|r| r.rssi_dbm)
        .collect();
    assert_eq!(w.len(), m.samples.unwrap() as usize);
    assert!((w.iter().sum::<f64>() / w.len() as f64 - m.value).abs() < 1e-9);
    // measurements_only skips the big files.
    let light = TrialReader::new()
        .measurements_only(true)
        .load(&dir)
        .unwrap();
    assert!(light.rssi.is_empty() && light.poses.is_empty());
    assert_eq!(light.measurements, trial.measurements);
    // A folder that already holds a trial is refused.
    let again = create_trial_folder(&dir, meta.clone(), RecorderOptions::default());
    assert!(matches!(again, Err(TrialError::Write { .. })));
}

#[test]
fn rover_folders_merge_onto_one_clock() {
    let tmp = tempfile::tempdir().unwrap();
    let group = tmp.path().join("trial-3");
    record(&group.join("rover-0"), 0, 1_000_000);
    record(&group.join("rover-1"), 1, 1_002_500);
    let t = TrialReader::new().load_any(&group).unwrap();
    assert_eq!(t.meta.robots, vec![0, 1]);
    assert_eq!(t.meta.start_unix_ms, 1_000_000);
    assert_eq!(t.name(), "trial-3");
    assert_eq!(t.meta.duration_s, Some(2.5 + 4.95));
    assert_eq!(t.measurements.len(), 2);
    let (a, b) = (&t.measurements[0], &t.measurements[1]);
    assert_eq!((a.robot, b.robot), (0, 1));
    assert!((b.t_s - a.t_s - 2.5).abs() < 1e-9, "{a:?} {b:?}");
    assert!(t.rssi.windows(2).all(|w| w[0].t_s <= w[1].t_s));
    let meta = TrialReader::read_meta_any(&group).unwrap();
    assert_eq!(meta.robots, vec![0, 1]);

    // The same robot in two folders cannot be merged.
    record(&group.join("rover-1b"), 1, 1_003_000);
    let e = TrialReader::new().load_any(&group).unwrap_err();
    assert!(matches!(e, TrialError::Merge { .. }), "{e}");
    assert!(e.to_string().contains("robot 1"), "{e}");
    // Nor an empty folder.
    let e = TrialReader::new().load_any(tmp.path()).unwrap_err();
    assert!(e.to_string().contains("trial.toml"), "{e}");
}

/// Writes a good folder, replaces `file`'s contents, loads, returns the error.
fn broken(file: &str, edit: impl Fn(&str) -> String) -> (TrialError, String) {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("t");
    record(&dir, 0, 0);
    let path = dir.join(file);
    let text = std::fs::read_to_string(&path).unwrap();
    let edited = edit(&text);
    assert_ne!(edited, text, "edit of {file} changed nothing");
    std::fs::write(&path, edited).unwrap();
    let e = TrialReader::new().node_count(14).load(&dir).unwrap_err();
    let msg = e.to_string();
    (e, msg)
}

/// Replaces field `col` of data line `line` (1 = header).
fn set_field(text: &str, line: usize, col: usize, value: &str) -> String {
    let mut lines: Vec<String> = text.lines().map(str::to_owned).collect();
    let mut fields: Vec<&str> = lines[line - 1].split(',').collect();
    fields[col] = value;
    lines[line - 1] = fields.join(",");
    lines.join("\n") + "\n"
}

#[test]
fn malformed_files_name_file_line_and_field() {
    let cases: [(&str, usize, usize, &str, &str); 12] = [
        (files::MEASUREMENTS, 2, 3, "-6o.5", "value"),
        // Finite, but no reading: sums of squares overflow and GBP loses every digit.
        (files::MEASUREMENTS, 2, 3, "-1e200", "value"),
        (files::RSSI, 6, 2, "1e12", "rssi_dbm"),
        // A dwell window that ends before it starts.
        (files::MEASUREMENTS, 2, 6, "-100", "window_end_s"),
        (files::MEASUREMENTS, 2, 2, "14", "node"),
        (files::MEASUREMENTS, 2, 1, "7", "robot"),
        (files::MEASUREMENTS, 2, 0, "", "t_s"),
        (files::MEASUREMENTS, 2, 4, "0", "samples"),
        (files::RSSI, 5, 3, "dbq", "source"),
        (files::RSSI, 7, 2, "inf", "rssi_dbm"),
        (files::POSES, 4, 2, "x", "x_m"),
        (files::ARRIVALS, 2, 2, "-1", "node"),
    ];
    for (file, line, col, value, field) in cases {
        let (e, msg) = broken(file, |t| set_field(t, line, col, value));
        assert_eq!(
            e.line_field(),
            Some((line as u64, field)),
            "{file}:{line} `{value}`: {msg}"
        );
        assert!(
            msg.contains(&format!("{file} line {line}, field `{field}`")),
            "{msg}"
        );
    }
    // A finished trial whose file lost rows (cut short or edited) is refused, naming it.
    let (e, msg) = broken(files::MEASUREMENTS, |t| {
        let mut lines: Vec<&str> = t.lines().collect();
        lines.pop();
        lines.join("\n") + "\n"
    });
    assert!(matches!(e, TrialError::Content { .. }), "{msg}");
    assert!(
        msg.contains("measurements.csv") && msg.contains("[counts]"),
        "{msg}"
    );
    // A missing column is reported at the header.
    let (e, msg) = broken(files::MEASUREMENTS, |t| t.replacen("value", "val", 1));
    assert_eq!(e.line_field(), Some((1, "value")), "{msg}");
    // A row with too many fields.
    let (e, msg) = broken(files::ARRIVALS, |t| t.replacen(",0\n", ",0,9\n", 1));
    assert!(matches!(e, TrialError::Line { line: 2, .. }), "{msg}");
    assert!(msg.contains("arrivals.csv line 2"), "{msg}");
    // trial.toml: the key is named.
    let (e, msg) = broken(files::META, |t| {
        t.replace("start_unix_ms = 0", "start_unix_ms = \"soon\"")
    });
    assert!(matches!(e, TrialError::Meta { .. }), "{msg}");
    assert!(
        msg.contains("trial.toml") && msg.contains("start_unix_ms"),
        "{msg}"
    );
    // measurements.csv is required; the others are not.
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("t");
    record(&dir, 0, 0);
    std::fs::remove_file(dir.join(files::POSES)).unwrap();
    assert!(TrialReader::new().load(&dir).unwrap().poses.is_empty());
    std::fs::remove_file(dir.join(files::MEASUREMENTS)).unwrap();
    let e = TrialReader::new().load(&dir).unwrap_err();
    assert!(matches!(e, TrialError::Missing { .. }), "{e}");
    assert!(e.to_string().contains("measurements.csv"), "{e}");
}
