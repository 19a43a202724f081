//! A CSV file read into memory with its header, and typed field access whose errors name the
//! file, the line and the column: the one CSV reader of recorded data (a trial's files here,
//! `swarmrank estimate`'s measurement CSV in the coordinator).

use csv::StringRecord;

use super::error::TrialError;

pub struct CsvTable {
    pub file: String,
    headers: Vec<String>,
    pub rows: Vec<(u64, StringRecord)>,
}

impl CsvTable {
    /// Parses `text` (header line first); blank lines are skipped.
    pub fn parse(text: &str, file: &str) -> Result<CsvTable, TrialError> {
        let mut rdr = csv::ReaderBuilder::new()
            .trim(csv::Trim::All)
            .from_reader(text.as_bytes());
        let line_err = |e: csv::Error, fallback: u64| TrialError::Line {
            file: file.to_owned(),
            line: e.position().map_or(fallback, |p| p.line()),
            reason: match e.kind() {
                csv::ErrorKind::UnequalLengths {
                    expected_len, len, ..
                } => format!("{len} fields where the header has {expected_len}"),
                _ => e.to_string(),
            },
        };
        let headers: Vec<String> = rdr
            .headers()
            .map_err(|e| line_err(e, 1))?
            .iter()
            .map(|h| h.trim_start_matches('\u{feff}').to_owned())
            .collect();
        if headers.iter().all(|h| h.is_empty()) {
            return Err(TrialError::Line {
                file: file.to_owned(),
                line: 1,
                reason: "empty file: expected a header line".into(),
            });
        }
        let mut rows = Vec::new();
        for (i, rec) in rdr.records().enumerate() {
            let rec = rec.map_err(|e| line_err(e, i as u64 + 2))?;
            let line = rec.position().map_or(i as u64 + 2, |p| p.line());
            rows.push((line, rec));
        }
        Ok(CsvTable {
            file: file.to_owned(),
            headers,
            rows,
        })
    }

    /// The header's column names (a leading byte-order mark removed).
    pub fn headers(&self) -> &[String] {
        &self.headers
    }

    pub fn col(&self, name: &str) -> Option<usize> {
        self.headers.iter().position(|h| h == name)
    }

    /// The column `name`, or an error at line 1 listing the header.
    pub fn require(&self, name: &str) -> Result<usize, TrialError> {
        self.col(name).ok_or_else(|| TrialError::Field {
            file: self.file.clone(),
            line: 1,
            field: name.to_owned(),
            reason: format!(
                "the header has no column `{name}` (found {:?})",
                self.headers
            ),
        })
    }

    pub fn row<'a>(&'a self, line: u64, rec: &'a StringRecord) -> Row<'a> {
        Row {
            file: &self.file,
            line,
            rec,
        }
    }
}

pub struct Row<'a> {
    file: &'a str,
    pub line: u64,
    rec: &'a StringRecord,
}

impl Row<'_> {
    pub fn error(&self, field: &str, reason: impl Into<String>) -> TrialError {
        TrialError::Field {
            file: self.file.to_owned(),
            line: self.line,
            field: field.to_owned(),
            reason: reason.into(),
        }
    }

    pub fn raw(&self, c: usize) -> &str {
        self.rec.get(c).unwrap_or("")
    }

    /// A finite number.
    pub fn f64(&self, c: usize, name: &str) -> Result<f64, TrialError> {
        let s = self.raw(c);
        s.parse::<f64>()
            .ok()
            .filter(|v| v.is_finite())
            .ok_or_else(|| self.error(name, format!("expected a finite number, got `{s}`")))
    }

    /// A reading (a value or an RSSI): finite and within
    /// [`swarmrank_agent::estimate::MAX_READING_MAGNITUDE`].
    pub fn reading(&self, c: usize, name: &str) -> Result<f64, TrialError> {
        let v = self.f64(c, name)?;
        if !swarmrank_agent::estimate::plausible_reading(v) {
            return Err(self.error(
                name,
                format!(
                    "expected a finite number of magnitude at most {:e}, got `{}` (not a \
                     plausible reading)",
                    swarmrank_agent::estimate::MAX_READING_MAGNITUDE,
                    self.raw(c)
                ),
            ));
        }
        Ok(v)
    }

    /// A time in seconds since the trial start: finite and `>= 0` (a negative time is from
    /// before the recording began, so another clock or a hand edit).
    pub fn time(&self, c: usize, name: &str) -> Result<f64, TrialError> {
        let t = self.f64(c, name)?;
        if t < 0.0 {
            return Err(self.error(
                name,
                format!("{t} is before the trial start (times are seconds from t_s = 0)"),
            ));
        }
        Ok(t)
    }

    /// A finite number or an empty field.
    pub fn opt_f64(&self, c: Option<usize>, name: &str) -> Result<Option<f64>, TrialError> {
        match c {
            Some(c) if !self.raw(c).is_empty() => self.f64(c, name).map(Some),
            _ => Ok(None),
        }
    }

    /// A whole number `>= 0` that fits `T`.
    pub fn uint<T: TryFrom<u64>>(&self, c: usize, name: &str, what: &str) -> Result<T, TrialError> {
        let s = self.raw(c);
        s.parse::<u64>()
            .ok()
            .and_then(|v| T::try_from(v).ok())
            .ok_or_else(|| {
                self.error(
                    name,
                    format!("expected {what} (a whole number >= 0), got `{s}`"),
                )
            })
    }

    pub fn opt_uint<T: TryFrom<u64>>(
        &self,
        c: Option<usize>,
        name: &str,
        what: &str,
    ) -> Result<Option<T>, TrialError> {
        match c {
            Some(c) if !self.raw(c).is_empty() => self.uint(c, name, what).map(Some),
            _ => Ok(None),
        }
    }

    /// A node id below `node_count` (when known).
    pub fn node(
        &self,
        c: usize,
        name: &str,
        node_count: Option<usize>,
    ) -> Result<usize, TrialError> {
        let node: usize = self.uint(c, name, "a node id")?;
        match node_count {
            Some(n) if node >= n => Err(self.error(
                name,
                format!(
                    "node {node} is not on the map ({n} nodes: 0..={})",
                    n.saturating_sub(1)
                ),
            )),
            _ => Ok(node),
        }
    }
}
