//! `trial.toml`: what the trial was (map, robots, start time, configuration echo).

use serde::{Deserialize, Serialize};

use super::error::TrialError;

/// The format version this crate writes and the newest it reads.
pub const FORMAT_VERSION: u32 = 1;

/// Rows per CSV file.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct RowCounts {
    pub rssi: u64,
    pub poses: u64,
    pub arrivals: u64,
    pub measurements: u64,
}

/// The contents of `trial.toml`. Unknown keys are ignored when reading.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrialMeta {
    pub format: u32,
    pub swarmrank_version: String,
    #[serde(default)]
    pub name: String,
    /// Embedded map name or path of the patrol graph (a relative path is relative to the
    /// directory `swarmrank replay` runs in).
    pub map: String,
    /// Robot ids recorded in this folder.
    pub robots: Vec<u32>,
    /// Wall-clock time of `t_s = 0`, ms since the Unix epoch (UTC).
    pub start_unix_ms: u64,
    /// The same, human readable (informational; `start_unix_ms` is authoritative).
    #[serde(default)]
    pub start_utc: String,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub duration_s: Option<f64>,
    #[serde(default)]
    pub notes: String,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub counts: Option<RowCounts>,
    /// Echo of the bridge configuration the trial ran with.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub bridge: Option<toml::Table>,
    /// Parameters of a synthetic trial.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub generator: Option<toml::Table>,
    /// How the rover's agent talked to the other rovers (absent: no peers file).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub peers: Option<PeerLinks>,
}

/// `[peers]` of `trial.toml`: the peers file and how it protects the links, so a trial run
/// with `insecure = true` or signing off says so in its own folder.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct PeerLinks {
    pub file: String,
    /// `tls`, `tls-no-name-check` or `insecure` (plain tcp).
    pub security: String,
    /// `on`: the rover signed what it originated and checked what others relayed (the
    /// default); `off`: `[signing] enabled = false`. Empty in trials recorded before it
    /// was written.
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub signing: String,
    /// The warnings printed at start for this setting.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub warnings: Vec<String>,
    /// The agent's refusal counts (kind, peer, reason, count), in this folder.
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub refusals_file: String,
}

impl TrialMeta {
    /// A description for a trial starting at `start_unix_ms` on `map` with `robots`.
    pub fn new(map: impl Into<String>, robots: Vec<u32>, start_unix_ms: u64) -> Self {
        TrialMeta {
            format: FORMAT_VERSION,
            swarmrank_version: env!("CARGO_PKG_VERSION").to_owned(),
            name: String::new(),
            map: map.into(),
            robots,
            start_unix_ms,
            start_utc: utc_string(start_unix_ms),
            duration_s: None,
            notes: String::new(),
            counts: None,
            bridge: None,
            generator: None,
            peers: None,
        }
    }

    /// Echoes a bridge configuration (or any serialisable settings) into `[bridge]`.
    pub fn with_bridge_config<T: Serialize>(mut self, config: &T) -> Result<Self, TrialError> {
        self.bridge = Some(to_table(config, "bridge")?);
        Ok(self)
    }

    /// Records generator parameters in `[generator]`.
    pub fn with_generator<T: Serialize>(mut self, params: &T) -> Result<Self, TrialError> {
        self.generator = Some(to_table(params, "generator")?);
        Ok(self)
    }

    pub fn to_toml_string(&self) -> Result<String, TrialError> {
        toml::to_string(self).map_err(|e| TrialError::Write {
            file: super::files::META.into(),
            reason: e.to_string(),
        })
    }

    /// Parses and checks `trial.toml` text; `file` names it in errors.
    pub fn from_toml_str(text: &str, file: &str) -> Result<Self, TrialError> {
        let meta: TrialMeta = toml::from_str(text).map_err(|e| TrialError::Meta {
            file: file.to_owned(),
            reason: e.to_string().trim_end().to_owned(),
        })?;
        let bad = |key: &str, reason: String| TrialError::Meta {
            file: file.to_owned(),
            reason: format!("key `{key}`: {reason}"),
        };
        if meta.format == 0 || meta.format > FORMAT_VERSION {
            return Err(bad(
                "format",
                format!(
                    "trial format {} is not readable by this swarmrank (reads 1..={FORMAT_VERSION}); \
                     it was written by swarmrank {}",
                    meta.format, meta.swarmrank_version
                ),
            ));
        }
        if meta.map.trim().is_empty() {
            return Err(bad("map", "must name the patrol map (e.g. lobby)".into()));
        }
        if meta.robots.is_empty() {
            return Err(bad(
                "robots",
                "must list the robot ids the trial recorded (e.g. [0])".into(),
            ));
        }
        let mut robots = meta.robots.clone();
        robots.sort_unstable();
        if let Some(w) = robots.windows(2).find(|w| w[0] == w[1]) {
            return Err(bad("robots", format!("robot {} is listed twice", w[0])));
        }
        if let Some(d) = meta.duration_s
            && !(d.is_finite() && d >= 0.0)
        {
            return Err(bad(
                "duration_s",
                format!("{d} must be a finite number >= 0"),
            ));
        }
        Ok(meta)
    }
}

fn to_table<T: Serialize>(v: &T, key: &str) -> Result<toml::Table, TrialError> {
    toml::Table::try_from(v).map_err(|e| TrialError::Write {
        file: super::files::META.into(),
        reason: format!("[{key}]: {e}"),
    })
}

/// `YYYY-MM-DDTHH:MM:SS.mmmZ` for ms since the Unix epoch.
pub fn utc_string(unix_ms: u64) -> String {
    let secs = unix_ms / 1000;
    let (days, rem) = (secs / 86_400, secs % 86_400);
    let (y, m, d) = civil_from_days(days as i64);
    format!(
        "{y:04}-{m:02}-{d:02}T{:02}:{:02}:{:02}.{:03}Z",
        rem / 3600,
        rem / 60 % 60,
        rem % 60,
        unix_ms % 1000
    )
}

/// Days since 1970-01-01 to (year, month, day), proleptic Gregorian (H. Hinnant's algorithm).
fn civil_from_days(z: i64) -> (i64, u32, u32) {
    let z = z + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = (doy - (153 * mp + 2) / 5 + 1) as u32;
    let m = if mp < 10 { mp + 3 } else { mp - 9 } as u32;
    let y = yoe + era * 400 + i64::from(m <= 2);
    (y, m, d)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn utc_strings() {
        assert_eq!(utc_string(0), "1970-01-01T00:00:00.000Z");
        assert_eq!(utc_string(1_714_651_200_123), "2024-05-02T12:00:00.123Z");
        assert_eq!(utc_string(951_782_400_000), "2000-02-29T00:00:00.000Z");
    }

    #[test]
    fn round_trip_and_checks() {
        let mut m = TrialMeta::new("lobby", vec![0, 3], 1_714_651_200_000);
        m.counts = Some(RowCounts {
            rssi: 5,
            ..RowCounts::default()
        });
        m = m
            .with_generator(
                &[("seed", 7)]
                    .into_iter()
                    .collect::<std::collections::BTreeMap<_, _>>(),
            )
            .unwrap();
        let text = m.to_toml_string().unwrap();
        let back = TrialMeta::from_toml_str(&text, "trial.toml").unwrap();
        assert_eq!(back, m);
        let e = TrialMeta::from_toml_str(&text.replace("format = 1", "format = 9"), "t.toml")
            .unwrap_err()
            .to_string();
        assert!(e.contains("t.toml") && e.contains("`format`"), "{e}");
        let e = TrialMeta::from_toml_str(&text.replace("robots = [0, 3]", "robots = [3, 3]"), "t")
            .unwrap_err()
            .to_string();
        assert!(e.contains("`robots`"), "{e}");
        let e = TrialMeta::from_toml_str(&text.replace("robots = [0, 3]", "robots = []"), "t")
            .unwrap_err()
            .to_string();
        assert!(e.contains("`robots`") && e.contains("must list"), "{e}");
        let e = TrialMeta::from_toml_str("format = 1\n", "t")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("swarmrank_version") || e.contains("missing"),
            "{e}"
        );
    }

    /// How the links were protected, signing included, survives the file; a trial written
    /// before `signing` was recorded still reads (empty).
    #[test]
    fn peer_links_record_the_protection_and_signing() {
        let mut m = TrialMeta::new("lobby", vec![1], 0);
        m.peers = Some(PeerLinks {
            file: "/etc/swarmrank/peers.toml".into(),
            security: "tls".into(),
            signing: "off".into(),
            warnings: vec!["signing.enabled = false: ...".into()],
            refusals_file: "agent-1.refusals.csv".into(),
        });
        let text = m.to_toml_string().unwrap();
        assert!(text.contains("signing = \"off\""), "{text}");
        assert_eq!(TrialMeta::from_toml_str(&text, "t").unwrap(), m);
        let old = text.replace("signing = \"off\"\n", "");
        let back = TrialMeta::from_toml_str(&old, "t").unwrap();
        assert_eq!(back.peers.unwrap().signing, "");
    }
}
