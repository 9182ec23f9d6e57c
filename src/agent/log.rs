//! The durable touch log: JSON Lines, appended and synced after every touch, so
//! a session that dies loses at most the touch being written.
//!
//! Line 1 is the header, every further line one touch:
//!
//! ```text
//! {"kind":"header","version":1,"plan":{…},"seed":7,"controller":{…},
//!  "planes":[{"name":"x","kind":"aligned","axis":"x"}, …],
//!  "references":[{"planes":["y","y_far"],"separation_mm":100.0,"facing":"outward"}],
//!  "ball_radius_mm":3.0}
//! {"kind":"touch","index":0,"plane":"x","joints_deg":[…6],"location":[X,Y,Z,O,A,T]}
//! {"kind":"failure","index":1,"plane":"x","reason":"no contact within 12.0 mm …"}
//! ```
//!
//! * `plan`, `controller`: free JSON for the agent (the plan it ran, what the
//!   controller said about itself); the identifier ignores them. `seed`: the
//!   seed of the plan's random configurations, or null.
//! * `planes`: [`PlaneSpec`]s; `references`: [`LengthReference`]s with an
//!   optional `facing` (see [`Facing`]: `outward` for a gauge block's outer faces,
//!   the default; `same-way`; `inward`); `ball_radius_mm`: the probe ball's
//!   radius, needed only with references (default 0).
//! * Touch fields are [`Touch`]'s, in the controller's units.
//! * A `failure` line records a touch index the agent gave up (the plan said
//!   skip, or retries ran out), so that a resumed collection neither retries it
//!   nor reuses its index.
//!
//! The reader keeps the touches before a damaged line and reports its number; a
//! last line without its newline that does not parse is a write torn by a crash,
//! dropped with a warning.

use crate::identify::Facing;
use crate::touch::{LengthReference, PlaneSpec, Touch, TouchSet};
use serde::{Deserialize, Serialize};
use std::fs::{File, OpenOptions};
use std::io::{self, Write};
use std::path::{Path, PathBuf};

pub const LOG_VERSION: u32 = 1;

/// A declared length reference with the facing of its faces.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ReferenceDecl {
    #[serde(flatten)]
    pub reference: LengthReference,
    #[serde(default)]
    pub facing: Facing,
}

/// The log's first line.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LogHeader {
    pub version: u32,
    #[serde(default)]
    pub plan: serde_json::Value,
    #[serde(default)]
    pub seed: Option<u64>,
    #[serde(default)]
    pub controller: serde_json::Value,
    pub planes: Vec<PlaneSpec>,
    #[serde(default)]
    pub references: Vec<ReferenceDecl>,
    #[serde(default)]
    pub ball_radius_mm: f64,
}

impl LogHeader {
    pub fn new(planes: Vec<PlaneSpec>) -> Self {
        LogHeader { version: LOG_VERSION, plan: serde_json::Value::Null, seed: None, controller: serde_json::Value::Null, planes, references: Vec::new(), ball_radius_mm: 0.0 }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "lowercase")]
enum Record {
    Header(LogHeader),
    Touch(Touch),
    Failure(FailedTouch),
}

/// A touch index given up, and why.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FailedTouch {
    pub index: u64,
    pub plane: String,
    pub reason: String,
}

/// Why a log could not be read or written.
#[derive(Debug, thiserror::Error)]
pub enum LogError {
    #[error("{path}: {source}")]
    Io { path: PathBuf, source: io::Error },
    #[error("{path}: line 1: {message}")]
    Header { path: PathBuf, message: String },
    #[error("{path}: line {line}: field {field:?}: {message}")]
    Invalid { path: PathBuf, line: usize, field: String, message: String },
}

/// A damaged line: the reader stopped there.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Damage {
    pub line: usize,
    pub message: String,
}

/// What was read.
#[derive(Debug, Clone, PartialEq)]
pub struct TouchLog {
    pub header: LogHeader,
    pub touches: Vec<Touch>,
    pub failures: Vec<FailedTouch>,
    /// Set if a line other than a torn last one failed to parse; `touches` holds
    /// those before it.
    pub damaged: Option<Damage>,
    pub warnings: Vec<String>,
}

impl TouchLog {
    /// The touches with their declarations, for the identifier.
    pub fn touch_set(&self) -> TouchSet {
        TouchSet { planes: self.header.planes.clone(), references: self.header.references.iter().map(|r| r.reference.clone()).collect(), touches: self.touches.clone() }
    }

    /// The index a resumed collection starts at: one past the last index the
    /// log accounts for, touched or given up.
    pub fn next_index(&self) -> u64 {
        let touched = self.touches.iter().map(|t| t.index + 1);
        let failed = self.failures.iter().map(|f| f.index + 1);
        touched.chain(failed).max().unwrap_or(0)
    }

    pub fn facings(&self) -> Vec<Facing> {
        self.header.references.iter().map(|r| r.facing).collect()
    }
}

/// Appends touches to a log, syncing each to the disk before returning.
pub struct TouchLogWriter {
    file: File,
    path: PathBuf,
}

impl TouchLogWriter {
    /// Creates a new log (an existing file is an error: never overwrite touches).
    pub fn create(path: impl AsRef<Path>, header: &LogHeader) -> Result<Self, LogError> {
        let path = path.as_ref().to_path_buf();
        let io = |source| LogError::Io { path: path.clone(), source };
        let file = OpenOptions::new().write(true).create_new(true).open(&path).map_err(io)?;
        let mut w = TouchLogWriter { file, path };
        w.write_record(&Record::Header(header.clone()))?;
        Ok(w)
    }

    /// Opens an existing log to append to (to resume a session). A torn last line
    /// is cut off first, so the next touch starts on a line of its own.
    pub fn append(path: impl AsRef<Path>) -> Result<(Self, TouchLog), LogError> {
        let path = path.as_ref().to_path_buf();
        let log = read_log(&path)?;
        if let Some(d) = &log.damaged {
            return Err(LogError::Invalid { path, line: d.line, field: "line".into(), message: format!("damaged ({}); repair the log before appending", d.message) });
        }
        let io = |source| LogError::Io { path: path.clone(), source };
        let text = std::fs::read(&path).map_err(io)?;
        let keep = text.iter().rposition(|&b| b == b'\n').map_or(0, |i| i + 1);
        let file = OpenOptions::new().write(true).open(&path).map_err(io)?;
        file.set_len(keep as u64).map_err(io)?;
        let mut file = file;
        use std::io::Seek;
        file.seek(io::SeekFrom::End(0)).map_err(io)?;
        Ok((TouchLogWriter { file, path }, log))
    }

    pub fn write_touch(&mut self, touch: &Touch) -> Result<(), LogError> {
        self.write_record(&Record::Touch(touch.clone()))
    }

    pub fn write_failure(&mut self, failure: &FailedTouch) -> Result<(), LogError> {
        self.write_record(&Record::Failure(failure.clone()))
    }

    fn write_record(&mut self, r: &Record) -> Result<(), LogError> {
        let mut line = serde_json::to_string(r).expect("records serialise");
        line.push('\n');
        let io = |source| LogError::Io { path: self.path.clone(), source };
        // One write of the whole line, then fsync: a crash leaves at most a torn
        // last line, which the reader drops.
        self.file.write_all(line.as_bytes()).map_err(io)?;
        self.file.sync_data().map_err(|source| LogError::Io { path: self.path.clone(), source })
    }
}

/// Reads a log file.
pub fn read_log(path: impl AsRef<Path>) -> Result<TouchLog, LogError> {
    let path = path.as_ref();
    let bytes = std::fs::read(path).map_err(|source| LogError::Io { path: path.to_path_buf(), source })?;
    parse_log(path, &bytes)
}

/// Parses a log's bytes (`path` only names it in errors).
pub fn parse_log(path: &Path, bytes: &[u8]) -> Result<TouchLog, LogError> {
    let pb = || path.to_path_buf();
    let ends_with_newline = bytes.last() == Some(&b'\n');
    let text = String::from_utf8_lossy(bytes);
    let lines: Vec<&str> = text.split_terminator('\n').collect();
    let Some(first) = lines.first() else {
        return Err(LogError::Header { path: pb(), message: "the log is empty: expected a header line".into() });
    };
    let header = match serde_json::from_str::<Record>(first.trim_end_matches('\r')) {
        Ok(Record::Header(h)) => h,
        Ok(Record::Touch(_) | Record::Failure(_)) => return Err(LogError::Header { path: pb(), message: "expected the header, found a touch".into() }),
        Err(e) => return Err(LogError::Header { path: pb(), message: format!("not a header: {e}") }),
    };
    if header.version != LOG_VERSION {
        return Err(LogError::Header { path: pb(), message: format!("version {} is not supported (this probecal reads version {LOG_VERSION})", header.version) });
    }
    let mut touches = Vec::new();
    let mut failures = Vec::new();
    let mut warnings = Vec::new();
    let mut damaged = None;
    for (k, raw) in lines.iter().enumerate().skip(1) {
        let line_no = k + 1;
        let line = raw.trim_end_matches('\r');
        if line.trim().is_empty() {
            continue;
        }
        let last = k + 1 == lines.len();
        match serde_json::from_str::<Record>(line) {
            Ok(Record::Touch(t)) => {
                if header.planes.iter().all(|p| p.name != t.plane) {
                    return Err(LogError::Invalid { path: pb(), line: line_no, field: "plane".into(), message: format!("plane {:?} is not declared in the header", t.plane) });
                }
                if let Some(j) = t.joints_deg.iter().position(|v| !v.is_finite()) {
                    return Err(LogError::Invalid { path: pb(), line: line_no, field: "joints_deg".into(), message: format!("J{} is not a finite number", j + 1) });
                }
                touches.push(t);
            }
            Ok(Record::Failure(f)) => failures.push(f),
            Ok(Record::Header(_)) => {
                damaged = Some(Damage { line: line_no, message: "a second header".into() });
                break;
            }
            Err(e) if last && !ends_with_newline => {
                warnings.push(format!("{}: line {line_no}: dropped a torn last line (a write cut off by a crash): {e}", path.display()));
            }
            Err(e) => {
                damaged = Some(Damage { line: line_no, message: e.to_string() });
                break;
            }
        }
    }
    Ok(TouchLog { header, touches, failures, damaged, warnings })
}

impl crate::agent::collect::TouchSink for TouchLogWriter {
    fn record(&mut self, touch: &Touch) -> io::Result<()> {
        self.write_touch(touch).map_err(io::Error::other)
    }

    fn record_failure(&mut self, index: u64, plane: &str, reason: &str) -> io::Result<()> {
        self.write_failure(&FailedTouch { index, plane: plane.to_string(), reason: reason.to_string() }).map_err(io::Error::other)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::touch::{Axis, PlaneKind};

    fn header() -> LogHeader {
        let mut h = LogHeader::new(vec![PlaneSpec { name: "x".into(), kind: PlaneKind::Aligned { axis: Axis::X } }]);
        h.seed = Some(7);
        h
    }

    fn touch(i: u64) -> Touch {
        Touch { index: i, plane: "x".into(), joints_deg: [1.0, -90.0, 90.0, 0.0, 45.0, i as f64], location: [1.0, 2.0, 3.0, 4.0, 5.0, 6.0] }
    }

    #[test]
    fn round_trip_and_resume() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("log.jsonl");
        let mut w = TouchLogWriter::create(&path, &header()).unwrap();
        w.write_touch(&touch(0)).unwrap();
        w.write_touch(&touch(1)).unwrap();
        drop(w);
        assert!(TouchLogWriter::create(&path, &header()).is_err(), "never overwrite a log");
        // A crash mid-write: half a line without its newline.
        let mut f = OpenOptions::new().append(true).open(&path).unwrap();
        f.write_all(br#"{"kind":"touch","index":2,"pla"#).unwrap();
        drop(f);
        let log = read_log(&path).unwrap();
        assert_eq!(log.touches, vec![touch(0), touch(1)]);
        assert_eq!(log.warnings.len(), 1, "{:?}", log.warnings);
        assert!(log.warnings[0].contains("line 4"), "{:?}", log.warnings);
        assert_eq!(log.header, header());
        let (mut w, _) = TouchLogWriter::append(&path).unwrap();
        w.write_touch(&touch(2)).unwrap();
        let log = read_log(&path).unwrap();
        assert_eq!(log.touches.len(), 3);
        assert!(log.warnings.is_empty() && log.damaged.is_none());
    }

    #[test]
    fn damaged_line_keeps_touches_before_it() {
        let mut text = serde_json::to_string(&Record::Header(header())).unwrap() + "\n";
        text += &(serde_json::to_string(&Record::Touch(touch(0))).unwrap() + "\n");
        text += "{\"kind\":\"touch\",\"index\":1,\"plane\":\"x\",\"joints_deg\":[1,2]}\n";
        text += &(serde_json::to_string(&Record::Touch(touch(2))).unwrap() + "\n");
        let log = parse_log(Path::new("t.jsonl"), text.as_bytes()).unwrap();
        assert_eq!(log.touches, vec![touch(0)]);
        assert_eq!(log.damaged.as_ref().unwrap().line, 3);
    }

    #[test]
    fn bad_header_and_undeclared_plane_name_the_line() {
        let e = parse_log(Path::new("t.jsonl"), b"{\"kind\":\"touch\"}\n").unwrap_err();
        assert!(e.to_string().contains("line 1"), "{e}");
        let mut text = serde_json::to_string(&Record::Header(header())).unwrap() + "\n";
        let mut t = touch(0);
        t.plane = "q".into();
        text += &(serde_json::to_string(&Record::Touch(t)).unwrap() + "\n");
        let e = parse_log(Path::new("t.jsonl"), text.as_bytes()).unwrap_err();
        assert!(e.to_string().contains("line 2") && e.to_string().contains("plane"), "{e}");
        let e = parse_log(Path::new("t.jsonl"), b"").unwrap_err();
        assert!(e.to_string().contains("empty"), "{e}");
    }
}
