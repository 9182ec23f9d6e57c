//! The durable touch log: JSON Lines, appended and synced after every touch, so
//! a session that dies loses at most the touch being written
//! (`protocols/touch-log.md`).
//!
//! Line 1 is the header ([`LogHeader`], version 2), every further line one
//! touch or one given-up index:
//!
//! ```text
//! {"kind":"header","version":2,
//!  "source":{"kind":"simulation","line":{"port":"/dev/pts/3","baud":9600,"power_on":true,"capture":null},
//!            "scenario":"mocks/scenarios/realistic.toml","scenario_seed":56},
//!  "plan":{…the agent's plan…},"seed":11,
//!  "features":[{"name":"x","kind":"aligned","axis":"x"}, …],
//!  "references":[{"planes":["step.low","step.high"],"separation_mm":25.0,"facing":"same-way"}],
//!  "ball_radius_mm":3.0}
//! {"kind":"touch","index":0,"plane":"x","joints_deg":[…6],"location":[X,Y,Z,O,A,T]}
//! {"kind":"failure","index":1,"plane":"x","reason":"no contact within 12.0 mm …"}
//! ```
//!
//! * Touch fields are [`Touch`]'s, in the controller's units; `plane` names the
//!   feature touched.
//! * A `failure` line records a touch index the agent gave up (the plan said
//!   skip, or retries ran out), so that a resumed collection neither retries it
//!   nor reuses its index.
//! * Version-1 logs (free-JSON `plan` and `controller`, `planes` for the
//!   features) are read and upgraded (`touch/header_v1.rs`), with a warning for
//!   anything that does not fit the typed header.
//!
//! The reader keeps the touches before a damaged line and reports its number; a
//! last line without its newline that does not parse is a write torn by a crash,
//! dropped with a warning, while one that parses is a complete record (kept, and
//! given its newline before a resumed session appends). Each index is accounted
//! for once, by a touch or a failure: an index used twice is an error naming both
//! lines, and appending needs the unbroken sequence 0, 1, 2, … (no gap, no jump).

pub use super::header::{LOG_VERSION, LogHeader, SerialLine, Source, StudySource};

use super::header_v1::HeaderV1;
use super::{Touch, TouchSet};
use crate::kinematics::listing::{PLAUSIBLE, TRANSFORMATION_FIELDS, echo_number as shown};
use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};
use std::fs::{File, OpenOptions};
use std::io::{self, Write};
use std::path::{Path, PathBuf};

/// The oldest version this probecal reads.
pub const OLDEST_READABLE_VERSION: u32 = 1;

/// A record as written: the header, a touch or a given-up index.
#[derive(Serialize)]
#[serde(tag = "kind", rename_all = "lowercase")]
enum Written<'a, P: Serialize> {
    Header(&'a LogHeader<P>),
    Touch(&'a Touch),
    Failure(&'a FailedTouch),
}

/// A line after the first, as read.
#[derive(Deserialize)]
#[serde(tag = "kind", rename_all = "lowercase")]
enum Line {
    Header(serde::de::IgnoredAny),
    Touch(Touch),
    Failure(FailedTouch),
}

/// A touch line read straight into its fields: the common line, without the
/// buffering of every field that finding the tag of [`Line`] first takes. A
/// line this does not read (another kind, a damaged one) is read as a
/// [`Line`], which gives its record or its error as before.
#[derive(Deserialize)]
struct TouchLine {
    kind: TouchKind,
    index: u64,
    plane: String,
    joints_deg: [f64; 6],
    location: [f64; 6],
}

/// The one kind [`TouchLine`] reads.
#[derive(Deserialize)]
#[serde(rename_all = "lowercase")]
enum TouchKind {
    Touch,
}

impl Line {
    fn parse(line: &str) -> serde_json::Result<Line> {
        match serde_json::from_str::<TouchLine>(line) {
            Ok(TouchLine { kind: TouchKind::Touch, index, plane, joints_deg, location }) => Ok(Line::Touch(Touch { index, plane, joints_deg, location })),
            Err(_) => serde_json::from_str::<Line>(line),
        }
    }
}

/// The first line's kind and version, read before the rest of it.
#[derive(Deserialize)]
struct FirstLine {
    kind: String,
    #[serde(default)]
    version: Option<u32>,
}

/// A touch index given up, and why.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FailedTouch {
    pub index: u64,
    pub plane: String,
    pub reason: String,
    /// A redraw: attempt `k` (0-based) at this index failed and the agent drew
    /// a new location for the same index, which a later record of the index
    /// settles (a touch, or the index given up). `None`: the index was given up.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub redraw: Option<u32>,
}

impl FailedTouch {
    /// Whether this record gives its index up (rather than record a redraw).
    pub fn gives_up(&self) -> bool {
        self.redraw.is_none()
    }
}

/// Why a log could not be read or written.
#[derive(Debug, thiserror::Error)]
pub enum LogError {
    #[error("{path}: {source}")]
    Io { path: PathBuf, source: io::Error },
    #[error("{path}: line 1: {message}")]
    Header { path: PathBuf, message: String },
    #[error("{path}: line {line}: field `{field}`: {message}")]
    Invalid { path: PathBuf, line: usize, field: String, message: String },
}

/// A damaged line: the reader stopped there.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Damage {
    pub line: usize,
    pub message: String,
}

/// What was read. `P` is the plan type of the header ([`LogHeader::plan`]).
#[derive(Debug, Clone, PartialEq)]
pub struct TouchLog<P> {
    pub header: LogHeader<P>,
    pub touches: Vec<Touch>,
    pub failures: Vec<FailedTouch>,
    /// Set if a line other than a torn last one failed to parse; `touches` holds
    /// those before it.
    pub damaged: Option<Damage>,
    pub warnings: Vec<String>,
    /// The line number of the last line, dropped as torn (a write cut off by a
    /// crash before it was complete), if there was one.
    pub torn_line: Option<usize>,
    /// The line of each record after the header, in file order: (line, index).
    records: Vec<(usize, u64)>,
}

impl<P> TouchLog<P> {
    /// The touches with their declarations, for the identifier.
    pub fn touch_set(&self) -> TouchSet {
        TouchSet::of_features(&self.header.features, self.header.references.clone(), self.touches.clone())
    }

    /// The index a resumed collection starts at: one past the last index the
    /// log accounts for, touched or given up.
    pub fn next_index(&self) -> u64 {
        let touched = self.touches.iter().map(|t| t.index + 1);
        // A redraw left without its settling record (a crash between the
        // two) leaves its index to be collected again.
        let failed = self.failures.iter().filter(|f| f.gives_up()).map(|f| f.index + 1);
        touched.chain(failed).max().unwrap_or(0)
    }

    /// Whether the log's indices are the unbroken sequence a collection writes,
    /// so that appending after the last one loses no touch and repeats none:
    /// the records after the header, touches and given-up indices alike, carry
    /// 0, 1, 2, … in file order. A gap, a jump past indices never collected, an
    /// index out of order or a first index other than 0 is an error naming the
    /// lines (duplicates were refused when the log was read).
    pub fn check_sequence(&self, path: &Path) -> Result<(), LogError> {
        let mut previous: Option<(usize, u64)> = None;
        for &(line, index) in &self.records {
            let expected = previous.map_or(0, |(_, i)| i + 1);
            if index != expected {
                let last = self.records.last().is_some_and(|&(l, _)| l == line);
                let message = match previous {
                    // index ≠ 0 here, so index − 1 is an index.
                    None => format!("the first record has index {index}; a collection starts at 0, so {} never collected", missing(0, index - 1)),
                    Some((pl, pi)) if index > expected => {
                        let what = if last { "a jump" } else { "a gap" };
                        format!("index {index} follows index {pi} on line {pl}: {what}, {} never collected", missing(expected, index - 1))
                    }
                    Some((pl, pi)) => format!("index {index} follows index {pi} on line {pl}: out of order"),
                };
                return Err(LogError::Invalid { path: path.to_path_buf(), line, field: "index".into(), message });
            }
            previous = Some((line, index));
        }
        Ok(())
    }
}

/// Appends touches to a log, syncing each to the disk before returning.
pub struct TouchLogWriter {
    file: File,
    path: PathBuf,
}

impl TouchLogWriter {
    /// Creates a new log (an existing file is an error: never overwrite touches).
    pub fn create<P: Serialize>(path: impl AsRef<Path>, header: &LogHeader<P>) -> Result<Self, LogError> {
        let path = path.as_ref().to_path_buf();
        if let Err(message) = check_features(header) {
            return Err(LogError::Header { path, message });
        }
        let io = |source| LogError::Io { path: path.clone(), source };
        let file = OpenOptions::new().write(true).create_new(true).open(&path).map_err(io)?;
        let mut w = TouchLogWriter { file, path };
        w.write_record(&Written::Header(header))?;
        Ok(w)
    }

    /// Opens an existing log to append to (to resume a session). A torn last line
    /// is cut off first, and a complete last record that lacks only its newline
    /// (a crash between the record and its line end) is kept and given its
    /// newline, so the next touch starts on a line of its own. A log whose
    /// indices are not the unbroken sequence 0, 1, 2, … is refused
    /// ([`TouchLog::check_sequence`]): appending to it would hide touches never
    /// collected.
    pub fn append<P: DeserializeOwned>(path: impl AsRef<Path>) -> Result<(Self, TouchLog<P>), LogError> {
        let path = path.as_ref().to_path_buf();
        let io = |source| LogError::Io { path: path.clone(), source };
        // One read: what is checked is what is cut.
        let text = std::fs::read(&path).map_err(io)?;
        let log = parse_log::<P>(&path, &text)?;
        if let Some(d) = &log.damaged {
            return Err(LogError::Invalid { path, line: d.line, field: "line".into(), message: format!("damaged ({}); repair the log before appending", d.message) });
        }
        log.check_sequence(&path)?;
        let after_last_newline = text.iter().rposition(|&b| b == b'\n').map_or(0, |i| i + 1);
        let tail_is_blank = text[after_last_newline..].iter().all(u8::is_ascii_whitespace);
        // Cut only what the reader dropped (a torn line) or nothing at all
        // (blanks); a record the reader kept stays.
        let keep = if log.torn_line.is_some() || tail_is_blank { after_last_newline } else { text.len() };
        let mut file = OpenOptions::new().write(true).open(&path).map_err(io)?;
        file.set_len(keep as u64).map_err(io)?;
        use std::io::Seek;
        file.seek(io::SeekFrom::End(0)).map_err(io)?;
        if keep > 0 && text[keep - 1] != b'\n' {
            file.write_all(b"\n").map_err(io)?;
            file.sync_data().map_err(io)?;
        }
        Ok((TouchLogWriter { file, path }, log))
    }

    pub fn write_touch(&mut self, touch: &Touch) -> Result<(), LogError> {
        self.write_record::<()>(&Written::Touch(touch))
    }

    pub fn write_failure(&mut self, failure: &FailedTouch) -> Result<(), LogError> {
        self.write_record::<()>(&Written::Failure(failure))
    }

    fn write_record<P: Serialize>(&mut self, r: &Written<'_, P>) -> Result<(), LogError> {
        let mut line = serde_json::to_string(r).expect("records serialise");
        line.push('\n');
        let io = |source| LogError::Io { path: self.path.clone(), source };
        // One write of the whole line, then fsync: a crash leaves at most a torn
        // last line, which the reader drops.
        self.file.write_all(line.as_bytes()).map_err(io)?;
        self.file.sync_data().map_err(|source| LogError::Io { path: self.path.clone(), source })
    }
}

/// "index 4 was" or "indices 12–24 were".
fn missing(from: u64, to: u64) -> String {
    if from == to { format!("index {from} was") } else { format!("indices {from}–{to} were") }
}

/// Feature names are unique and a sphere's radius is a positive length.

fn check_features<P>(header: &LogHeader<P>) -> Result<(), String> {
    // A negative radius reads as the other facing, a huge one as degenerate
    // touches far downstream: both are refused here, by field.
    if !(header.ball_radius_mm.is_finite() && (0.0..=PLAUSIBLE.cartesian_mm).contains(&header.ball_radius_mm)) {
        return Err(format!("field `ball_radius_mm`: the probe's ball radius must be from 0 to {} mm, got {}", PLAUSIBLE.cartesian_mm, shown(header.ball_radius_mm)));
    }
    for (i, f) in header.features.iter().enumerate() {
        if header.features[..i].iter().any(|g| g.name == f.name) {
            return Err(format!("field `features[{i}].name`: feature {:?} is declared twice", f.name));
        }
        if let Some(s) = f.sphere()
            && !(s.radius_mm.is_finite() && s.radius_mm > 0.0)
        {
            return Err(format!("field `features[{i}].radius_mm`: sphere {:?} needs a positive radius, got {}", f.name, s.radius_mm));
        }
    }
    Ok(())
}

/// Reads a log file.
pub fn read_log<P: DeserializeOwned>(path: impl AsRef<Path>) -> Result<TouchLog<P>, LogError> {
    let path = path.as_ref();
    let bytes = std::fs::read(path).map_err(|source| LogError::Io { path: path.to_path_buf(), source })?;
    parse_log(path, &bytes)
}

/// The header of the first line, of any version this probecal reads.
fn parse_header<P: DeserializeOwned>(first: &str) -> Result<(LogHeader<P>, Vec<String>), String> {
    let head: FirstLine = serde_json::from_str(first).map_err(|e| format!("not a header: {e}"))?;
    if head.kind != "header" {
        return Err(format!("expected the header, found a {} record", head.kind));
    }
    match head.version {
        None => Err("the header has no `version`".into()),
        Some(1) => {
            let v1: HeaderV1 = serde_json::from_str(first).map_err(|e| format!("not a version-1 header: {e}"))?;
            Ok(v1.upgrade())
        }
        Some(LOG_VERSION) => {
            let h: LogHeader<P> = serde_json::from_str(first).map_err(|e| format!("not a version-{LOG_VERSION} header: {e}"))?;
            Ok((h, Vec::new()))
        }
        Some(v) => Err(format!("version {v} is not supported (this probecal reads versions {OLDEST_READABLE_VERSION} to {LOG_VERSION})")),
    }
}

/// Parses a log's bytes (`path` only names it in errors).
pub fn parse_log<P: DeserializeOwned>(path: &Path, bytes: &[u8]) -> Result<TouchLog<P>, LogError> {
    let pb = || path.to_path_buf();
    // A UTF-8 byte-order mark (an editor on Windows saved the log) is not part
    // of the header.
    let bytes = bytes.strip_prefix(b"\xEF\xBB\xBF").unwrap_or(bytes);
    let ends_with_newline = bytes.last() == Some(&b'\n');
    // A valid log is checked by `from_utf8`'s fast path (`from_utf8_lossy`
    // walks it chunk by chunk: 4 % of identify's instructions on a 69 120-touch
    // log); an invalid one is made lossy as before, to be refused line by line.
    let text = match std::str::from_utf8(bytes) {
        Ok(text) => std::borrow::Cow::Borrowed(text),
        Err(_) => String::from_utf8_lossy(bytes),
    };
    let lines: Vec<&str> = text.split_terminator('\n').collect();
    let Some(first) = lines.first() else {
        return Err(LogError::Header { path: pb(), message: "the log is empty: expected a header line".into() });
    };
    let (header, header_warnings) = parse_header::<P>(first.trim_end_matches('\r')).map_err(|message| LogError::Header { path: pb(), message })?;
    check_features(&header).map_err(|message| LogError::Header { path: pb(), message })?;
    let mut touches = Vec::new();
    let mut failures = Vec::new();
    let mut warnings: Vec<String> = header_warnings.into_iter().map(|w| format!("{}: {w}", path.display())).collect();
    let mut damaged = None;
    let mut torn_line = None;
    let mut records: Vec<(usize, u64)> = Vec::new();
    // Every index is used once: by one touch or one given-up index (the
    // agent never reuses an index). While the indices rise, as the agent
    // writes them, none can repeat and none is looked up; the first that does
    // not rise puts those of `records` so far into a map, index → the line
    // that has it, and every later one is checked against it.
    let mut highest: Option<u64> = None;
    let mut first_line_of: Option<std::collections::HashMap<u64, usize>> = None;
    let mut once = |index: u64, line_no: usize, records: &[(usize, u64)]| -> Result<(), LogError> {
        let first_line_of = match &mut first_line_of {
            None if highest.is_none_or(|h| index > h) => {
                highest = Some(index);
                return Ok(());
            }
            None => first_line_of.insert(records.iter().map(|&(line, index)| (index, line)).collect()),
            Some(map) => map,
        };
        if let Some(&earlier) = first_line_of.get(&index) {
            return Err(LogError::Invalid { path: pb(), line: line_no, field: "index".into(), message: format!("index {index} is used twice: on line {earlier} and on line {line_no}") });
        }
        first_line_of.insert(index, line_no);
        Ok(())
    };
    for (k, raw) in lines.iter().enumerate().skip(1) {
        let line_no = k + 1;
        let line = raw.trim_end_matches('\r');
        if line.trim().is_empty() {
            continue;
        }
        let last = k + 1 == lines.len();
        match Line::parse(line) {
            Ok(Line::Touch(t)) => {
                if header.feature(&t.plane).is_none() {
                    return Err(LogError::Invalid { path: pb(), line: line_no, field: "plane".into(), message: format!("plane {:?} is not a feature the header declares", t.plane) });
                }
                if let Some(j) = t.joints_deg.iter().position(|v| !v.is_finite()) {
                    return Err(LogError::Invalid { path: pb(), line: line_no, field: "joints_deg".into(), message: format!("J{} is not a finite number", j + 1) });
                }
                // No PUMA 560 joint reads beyond a turn, nor a location beyond
                // the listings' plausible range: such a number is a corrupted
                // reading, named here rather than met as a failed calibration.
                if let Some(j) = t.joints_deg.iter().position(|v| v.abs() > PLAUSIBLE.angle_deg) {
                    return Err(LogError::Invalid { path: pb(), line: line_no, field: "joints_deg".into(), message: format!("J{} = {} is beyond ±{}°: no joint reads that", j + 1, shown(t.joints_deg[j]), PLAUSIBLE.angle_deg) });
                }
                if let Some(k) = t.location.iter().enumerate().position(|(k, v)| !(v.abs() <= if k < 3 { PLAUSIBLE.cartesian_mm } else { PLAUSIBLE.angle_deg })) {
                    let (limit, unit) = if k < 3 { (PLAUSIBLE.cartesian_mm, " mm") } else { (PLAUSIBLE.angle_deg, "°") };
                    return Err(LogError::Invalid { path: pb(), line: line_no, field: "location".into(), message: format!("{} = {} is not a number within ±{limit}{unit}", TRANSFORMATION_FIELDS[k], shown(t.location[k])) });
                }
                once(t.index, line_no, &records)?;
                records.push((line_no, t.index));
                touches.push(t);
            }
            // A redraw is an attempt, not the index's record: the touch or
            // the given-up record that follows it is.
            Ok(Line::Failure(f)) if !f.gives_up() => failures.push(f),
            Ok(Line::Failure(f)) => {
                once(f.index, line_no, &records)?;
                records.push((line_no, f.index));
                failures.push(f);
            }
            Ok(Line::Header(_)) => {
                damaged = Some(Damage { line: line_no, message: "a second header".into() });
                break;
            }
            Err(e) if last && !ends_with_newline => {
                torn_line = Some(line_no);
                warnings.push(format!("{}: line {line_no}: dropped a torn last line (a write cut off by a crash): {e}", path.display()));
            }
            Err(e) => {
                damaged = Some(Damage { line: line_no, message: e.to_string() });
                break;
            }
        }
    }
    Ok(TouchLog { header, touches, failures, damaged, warnings, torn_line, records })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::touch::{Axis, FeatureKind, FeatureSpec};

    /// A stand-in for the agent's plan: the log only writes and reads it.
    #[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
    struct TestPlan {
        name: String,
    }

    fn line() -> SerialLine {
        SerialLine { port: "/dev/ttyUSB0".into(), baud: 9600, power_on: false, capture: None }
    }

    fn header() -> LogHeader<TestPlan> {
        let mut h = LogHeader::new(Source::Serial { line: line() }, vec![FeatureSpec { name: "x".into(), kind: FeatureKind::Aligned { axis: Axis::X } }]);
        h.seed = Some(7);
        h.plan = Some(TestPlan { name: "p".into() });
        h
    }

    fn touch(i: u64) -> Touch {
        Touch { index: i, plane: "x".into(), joints_deg: [1.0, -90.0, 90.0, 0.0, 45.0, i as f64], location: [1.0, 2.0, 3.0, 4.0, 5.0, 6.0] }
    }

    fn text_of(header: &LogHeader<TestPlan>, touches: &[Touch]) -> String {
        let mut text = serde_json::to_string(&Written::Header(header)).unwrap() + "\n";
        for t in touches {
            text += &(serde_json::to_string(&Written::<()>::Touch(t)).unwrap() + "\n");
        }
        text
    }

    /// A joint beyond a turn, a location beyond the listings' plausible range
    /// and a negative ball radius are corrupted numbers: refused by line and
    /// field (they were read, and met later as a failed calibration or as the
    /// other facing).
    #[test]
    fn implausible_readings_and_radius_are_refused_by_line_and_field() {
        let text_with = |t: Touch| text_of(&header(), &[touch(0), t]);
        let mut wild_joint = touch(1);
        wild_joint.joints_deg[1] = 1e5;
        let mut wild_location = touch(1);
        wild_location.location[2] = 1e308;
        let mut turn = touch(1);
        turn.joints_deg[5] = -360.0;
        for (text, field, says) in [(text_with(wild_joint), "joints_deg", "J2 = 100000 is beyond ±360°"), (text_with(wild_location), "location", "Z = 1e308 is not a number within ±5000 mm")] {
            match parse_log::<TestPlan>(Path::new("t.jsonl"), text.as_bytes()) {
                Err(LogError::Invalid { line, field: f, message, .. }) => {
                    assert_eq!((line, f.as_str()), (3, field), "{message}");
                    assert!(message.contains(says), "{message}");
                }
                other => panic!("{field}: {other:?}"),
            }
        }
        // A byte-order mark before the header is skipped.
        let bom = [&b"\xEF\xBB\xBF"[..], text_of(&header(), &[touch(0)]).as_bytes()].concat();
        assert_eq!(parse_log::<TestPlan>(Path::new("t.jsonl"), &bom).unwrap().touches, vec![touch(0)]);
        // A whole turn is still a reading (J6 spans ±266°; a listing may write
        // one turn either way).
        assert!(parse_log::<TestPlan>(Path::new("t.jsonl"), text_with(turn).as_bytes()).is_ok());
        let mut h = header();
        h.ball_radius_mm = -3.0;
        match parse_log::<TestPlan>(Path::new("t.jsonl"), text_of(&h, &[touch(0)]).as_bytes()) {
            Err(LogError::Header { message, .. }) => assert!(message.contains("`ball_radius_mm`") && message.contains("-3"), "{message}"),
            other => panic!("{other:?}"),
        }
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
        let log = read_log::<TestPlan>(&path).unwrap();
        assert_eq!(log.touches, vec![touch(0), touch(1)]);
        assert_eq!(log.warnings.len(), 1, "{:?}", log.warnings);
        assert!(log.warnings[0].contains("line 4"), "{:?}", log.warnings);
        assert_eq!(log.header, header());
        let (mut w, _) = TouchLogWriter::append::<TestPlan>(&path).unwrap();
        w.write_touch(&touch(2)).unwrap();
        let log = read_log::<TestPlan>(&path).unwrap();
        assert_eq!(log.touches.len(), 3);
        assert!(log.warnings.is_empty() && log.damaged.is_none());
    }

    /// A crash between a record and its newline (issue: `head -6 LOG; sed -n 7p
    /// LOG | tr -d '\n'`): the last touch is complete, so resuming keeps it,
    /// writes its newline, and goes on at the next index. Before, `append` cut
    /// the line and the resumed log had no index 5.
    #[test]
    fn a_complete_last_record_without_its_newline_is_kept_on_resume() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("log.jsonl");
        let whole = text_of(&header(), &(0..6).map(touch).collect::<Vec<_>>());
        std::fs::write(&path, whole.strip_suffix('\n').unwrap()).unwrap();
        let (mut w, log) = TouchLogWriter::append::<TestPlan>(&path).unwrap();
        assert_eq!((log.touches.len(), log.next_index(), log.torn_line), (6, 6, None), "{:?}", log.warnings);
        w.write_touch(&touch(6)).unwrap();
        let log = read_log::<TestPlan>(&path).unwrap();
        assert_eq!(log.touches, (0..7).map(touch).collect::<Vec<_>>());
        assert!(log.warnings.is_empty() && log.damaged.is_none(), "{:?}", log.warnings);
        assert!(std::fs::read_to_string(&path).unwrap().ends_with("}\n"));
        // A header alone without its newline is kept too (it was cut to nothing).
        let path = dir.path().join("header.jsonl");
        std::fs::write(&path, text_of(&header(), &[]).trim_end()).unwrap();
        let (mut w, _) = TouchLogWriter::append::<TestPlan>(&path).unwrap();
        w.write_touch(&touch(0)).unwrap();
        let log = read_log::<TestPlan>(&path).unwrap();
        assert_eq!((log.header, log.touches), (header(), vec![touch(0)]));
    }

    fn failure(i: u64) -> String {
        serde_json::to_string(&Written::<()>::Failure(&FailedTouch { index: i, plane: "x".into(), reason: "no contact".into(), redraw: None })).unwrap() + "\n"
    }

    /// An index accounts for one touch or one given-up index: twice is an
    /// error naming both lines, whether two touches or a touch and a failure.
    #[test]
    fn an_index_used_twice_is_refused_with_both_lines() {
        let text = text_of(&header(), &[touch(0), touch(1), touch(2), touch(1)]);
        let e = parse_log::<TestPlan>(Path::new("t.jsonl"), text.as_bytes()).unwrap_err().to_string();
        assert!(e.contains("t.jsonl: line 5: field `index`") && e.contains("index 1 is used twice: on line 3 and on line 5"), "{e}");
        let text = text_of(&header(), &[touch(0), touch(1)]) + &failure(0);
        let e = parse_log::<TestPlan>(Path::new("t.jsonl"), text.as_bytes()).unwrap_err().to_string();
        assert!(e.contains("line 4") && e.contains("on line 2 and on line 4"), "{e}");
        // Out of order (the check no longer rides on rising indices): a
        // repeat of an index from before or after the first fall is refused.
        for (touches, want) in [([2, 0, 1, 0], "index 0 is used twice: on line 3 and on line 5"), ([1, 2, 0, 1], "index 1 is used twice: on line 2 and on line 5")] {
            let text = text_of(&header(), &touches.map(touch));
            let e = parse_log::<TestPlan>(Path::new("t.jsonl"), text.as_bytes()).unwrap_err().to_string();
            assert!(e.contains(want), "{touches:?}: {e}");
            let unique = text_of(&header(), &touches[..3].iter().copied().map(touch).collect::<Vec<_>>());
            assert_eq!(parse_log::<TestPlan>(Path::new("t.jsonl"), unique.as_bytes()).unwrap().touches.len(), 3, "{touches:?}");
        }
        // Touches and failures in one sequence read fine.
        let text = text_of(&header(), &[touch(0)]) + &failure(1) + &serde_json::to_string(&Written::<()>::Touch(&touch(2))).unwrap() + "\n";
        let log = parse_log::<TestPlan>(Path::new("t.jsonl"), text.as_bytes()).unwrap();
        assert_eq!((log.touches.len(), log.failures.len(), log.next_index()), (2, 1, 3));
        log.check_sequence(Path::new("t.jsonl")).unwrap();
    }

    /// Redraw records (an attempt at an index failed, a new location was
    /// drawn) precede the index's own record and are not a second use of it;
    /// a log that ends on one resumes at that index.
    #[test]
    fn redraws_precede_their_index_and_a_log_ending_on_one_resumes_there() {
        let redraw = |i: u64, k: u32| serde_json::to_string(&Written::<()>::Failure(&FailedTouch { index: i, plane: "x".into(), reason: "joint limit".into(), redraw: Some(k) })).unwrap() + "\n";
        let text = text_of(&header(), &[touch(0)]) + &redraw(1, 0) + &redraw(1, 1) + &serde_json::to_string(&Written::<()>::Touch(&touch(1))).unwrap() + "\n" + &redraw(2, 0);
        let log = parse_log::<TestPlan>(Path::new("t.jsonl"), text.as_bytes()).unwrap();
        assert_eq!((log.touches.len(), log.failures.len(), log.next_index()), (2, 3, 2));
        log.check_sequence(Path::new("t.jsonl")).unwrap();
        // A redraw does not excuse a second final record.
        let text = text_of(&header(), &[touch(0), touch(1)]) + &redraw(1, 0) + &failure(1);
        let e = parse_log::<TestPlan>(Path::new("t.jsonl"), text.as_bytes()).unwrap_err().to_string();
        assert!(e.contains("index 1 is used twice: on line 3 and on line 5"), "{e}");
    }

    /// Appending needs 0, 1, 2, …: a gap, a jump (last index 25 after 11: 12–24 would never be collected) and a first index other
    /// than 0 are refused with the line; the file is left as it was.
    #[test]
    fn appending_refuses_a_gap_a_jump_and_a_late_start() {
        let dir = tempfile::tempdir().unwrap();
        let cases: [(Vec<u64>, &str); 3] = [
            ((0..4).chain(5..8).collect(), "line 6: field `index`: index 5 follows index 3 on line 5: a gap, index 4 was never collected"),
            ((0..12).chain([25]).collect(), "line 14: field `index`: index 25 follows index 11 on line 13: a jump, indices 12–24 were never collected"),
            ((3..6).collect(), "line 2: field `index`: the first record has index 3; a collection starts at 0, so indices 0–2 were never collected"),
        ];
        for (k, (indices, want)) in cases.into_iter().enumerate() {
            let path = dir.path().join(format!("{k}.jsonl"));
            let text = text_of(&header(), &indices.iter().map(|&i| touch(i)).collect::<Vec<_>>());
            std::fs::write(&path, &text).unwrap();
            let e = TouchLogWriter::append::<TestPlan>(&path).err().expect("refused").to_string();
            assert!(e.contains(want), "{indices:?}: {e}");
            assert_eq!(std::fs::read_to_string(&path).unwrap(), text, "the refused log is untouched");
            // Reading it (for identify) is fine: the touches are what they are.
            assert_eq!(read_log::<TestPlan>(&path).unwrap().touches.len(), indices.len());
        }
    }

    #[test]
    fn damaged_line_keeps_touches_before_it() {
        let mut text = text_of(&header(), &[touch(0)]);
        text += "{\"kind\":\"touch\",\"index\":1,\"plane\":\"x\",\"joints_deg\":[1,2]}\n";
        text += &(serde_json::to_string(&Written::<()>::Touch(&touch(2))).unwrap() + "\n");
        let log = parse_log::<TestPlan>(Path::new("t.jsonl"), text.as_bytes()).unwrap();
        assert_eq!(log.touches, vec![touch(0)]);
        assert_eq!(log.damaged.as_ref().unwrap().line, 3);
        // A second header is damage too.
        let text = text_of(&header(), &[touch(0)]) + &text_of(&header(), &[]);
        let log = parse_log::<TestPlan>(Path::new("t.jsonl"), text.as_bytes()).unwrap();
        assert_eq!(log.damaged, Some(Damage { line: 3, message: "a second header".into() }));
    }

    #[test]
    fn bad_header_and_undeclared_plane_name_the_line() {
        let e = parse_log::<TestPlan>(Path::new("t.jsonl"), b"{\"kind\":\"touch\"}\n").unwrap_err();
        assert!(e.to_string().contains("line 1") && e.to_string().contains("found a touch"), "{e}");
        let mut t = touch(0);
        t.plane = "q".into();
        let e = parse_log::<TestPlan>(Path::new("t.jsonl"), text_of(&header(), &[t]).as_bytes()).unwrap_err();
        assert!(e.to_string().contains("line 2") && e.to_string().contains("plane"), "{e}");
        let e = parse_log::<TestPlan>(Path::new("t.jsonl"), b"").unwrap_err();
        assert!(e.to_string().contains("empty"), "{e}");
        let v3 = text_of(&header(), &[]).replace("\"version\":2", "\"version\":3");
        let e = parse_log::<TestPlan>(Path::new("t.jsonl"), v3.as_bytes()).unwrap_err();
        assert!(e.to_string().contains("version 3 is not supported"), "{e}");
    }

    /// Feature declarations are checked on both sides: a name twice, a sphere
    /// without a positive radius. A sphere itself is a feature like a plane.
    #[test]
    fn features_are_checked_and_spheres_kept() {
        let mut h = header();
        h.features.push(FeatureSpec { name: "ball".into(), kind: FeatureKind::Sphere { radius_mm: 12.7 } });
        let mut on_ball = touch(1);
        on_ball.plane = "ball".into();
        let log = parse_log::<TestPlan>(Path::new("t.jsonl"), text_of(&h, &[touch(0), on_ball]).as_bytes()).unwrap();
        let set = log.touch_set();
        assert_eq!((set.planes.len(), set.spheres.len(), set.touches.len()), (1, 1, 2));
        assert_eq!(set.spheres[0].radius_mm, 12.7);
        h.features[1].kind = FeatureKind::Sphere { radius_mm: -1.0 };
        let e = parse_log::<TestPlan>(Path::new("t.jsonl"), text_of(&h, &[]).as_bytes()).unwrap_err().to_string();
        assert!(e.contains("features[1].radius_mm") && e.contains("ball"), "{e}");
        let dir = tempfile::tempdir().unwrap();
        let e = TouchLogWriter::create(dir.path().join("a.jsonl"), &h).err().unwrap().to_string();
        assert!(e.contains("features[1].radius_mm"), "{e}");
        h.features[1] = h.features[0].clone();
        let e = parse_log::<TestPlan>(Path::new("t.jsonl"), text_of(&h, &[]).as_bytes()).unwrap_err().to_string();
        assert!(e.contains("declared twice"), "{e}");
    }

    /// A version-1 header, as `probecal run --sim` wrote it, reads as the typed
    /// header: the plan, the simulated controller with its scenario and seed,
    /// the planes as features, the reference with its facing. A plan of another
    /// shape is left out with a warning that says so, without Rust debug text.
    #[test]
    fn version_1_headers_are_upgraded() {
        let v1 = r#"{"kind":"header","version":1,"plan":{"name":"realistic"},"seed":11,"controller":{"baud":9600,"capture":null,"port":"/dev/pts/0","power_on":true,"scenario":"s.toml","scenario_seed":56,"sim":true},"planes":[{"name":"x","kind":"aligned","axis":"x"}],"references":[{"planes":["x","x"],"separation_mm":25.0,"facing":"same-way"}],"ball_radius_mm":3.0}"#;
        let text = format!("{v1}\n{}\n", serde_json::to_string(&Written::<()>::Touch(&touch(0))).unwrap());
        let log = parse_log::<TestPlan>(Path::new("v1.jsonl"), text.as_bytes()).unwrap();
        let h = &log.header;
        assert_eq!(h.version, 1);
        assert_eq!(h.plan, Some(TestPlan { name: "realistic".into() }));
        assert_eq!(h.source, Source::Simulation { line: SerialLine { port: "/dev/pts/0".into(), baud: 9600, power_on: true, capture: None }, scenario: "s.toml".into(), scenario_seed: Some(56) });
        assert_eq!((h.seed, h.ball_radius_mm, h.references[0].facing), (Some(11), 3.0, crate::touch::Facing::SameWay));
        assert_eq!(log.touches, vec![touch(0)]);
        assert!(log.warnings.is_empty(), "{:?}", log.warnings);
        let odd = text.replace(r#"{"name":"realistic"}"#, r#"{"title":7}"#);
        let log = parse_log::<TestPlan>(Path::new("v1.jsonl"), odd.as_bytes()).unwrap();
        assert_eq!(log.header.plan, None);
        assert_eq!(log.warnings.len(), 1, "{:?}", log.warnings);
        let w = &log.warnings[0];
        assert!(w.contains("v1.jsonl: line 1") && w.contains("plan") && !w.contains("Some(") && !w.contains("String("), "{w}");
        // A study's log: no plan, the study's settings as the source.
        let study = r#"{"kind":"header","version":1,"plan":{"config":{"seed":4,"linear_error_mm":2.0,"angular_error_rad":0.02,"probe_noise_mm":0.0,"joint_noise_deg":0.001,"length_reference_mm":null,"per_plane":60,"calibration_per_plane":40,"model":"difference"},"study":"thesis §5.5.1"},"seed":4,"controller":{"kind":"simulated","note":"n"},"planes":[{"name":"x","kind":"aligned","axis":"x"}],"references":[],"ball_radius_mm":3.0}"#;
        let log = parse_log::<TestPlan>(Path::new("s.jsonl"), format!("{study}\n").as_bytes()).unwrap();
        let Source::Study(s) = &log.header.source else { panic!("{:?}", log.header.source) };
        assert_eq!((s.study.as_str(), s.seed, s.joint_noise_deg, s.per_plane), ("thesis §5.5.1", 4, 0.001, 60));
        assert!(log.header.plan.is_none() && log.warnings.is_empty(), "{:?}", log.warnings);
    }
}
