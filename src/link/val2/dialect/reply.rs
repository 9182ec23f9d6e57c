//! What the controller prints between the echo and the prompt (spec §5): the
//! reply types, their formatting (the mock's side) and the incremental,
//! check-then-parse reply parser (the host's side).

use super::error::ControllerError;
use super::location::LocationName;
use super::scan::Cursor;
use super::{LF, MAX_REPLY, PROMPT};

/// A location of a listing.
#[derive(Debug, Clone, PartialEq)]
pub struct ListedLocation {
    pub name: LocationName,
    /// X Y Z O A T for a transformation, J1 … J6 for a precision point.
    pub values: [f64; 6],
}

/// Fine or coarse positioning.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Accuracy {
    Fine,
    Coarse,
}

/// The probe as the controller sees it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ProbeState {
    /// Not triggered.
    Off,
    /// Triggered: the stylus is deflected.
    On,
    Damaged,
}

/// The STATUS block (spec §5.4).
#[derive(Debug, Clone, PartialEq)]
pub struct Status {
    pub power: bool,
    pub calibrated: bool,
    pub speed: f64,
    pub accuracy: Accuracy,
    pub tool: [f64; 6],
    pub probe: ProbeState,
    pub last_error: Option<ControllerError>,
    /// `Clock: s`: the controller's own clock, seconds since it started
    /// (spec §5.4). The simulated controller prints it (its simulated time);
    /// VAL II does not, and then it is `None`.
    pub clock_s: Option<f64>,
}

/// What the controller answers, between the echo and the prompt.
#[derive(Debug, Clone, PartialEq)]
pub enum Reply {
    /// No output: the command was done.
    Ok,
    Error(ControllerError),
    /// WHERE: X Y Z O A T and J1 … J6.
    Where { location: [f64; 6], joints: [f64; 6] },
    /// Bare TOOL: the tool transformation.
    Tool([f64; 6]),
    /// DO TYPE SIG(n).
    Signal(bool),
    Listing(Vec<ListedLocation>),
    Status(Status),
}

/// Why a complete reply could not be read; the text is kept so that an error
/// message can show what came.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ReplyError {
    #[error("reply line {line} `{text}`: {reason}")]
    Malformed { line: usize, text: String, reason: String },
    #[error("reply longer than {limit} bytes without a prompt")]
    TooLong { limit: usize },
}

fn malformed(line: usize, text: &str, reason: impl Into<String>) -> ReplyError {
    ReplyError::Malformed { line, text: text.to_string(), reason: reason.into() }
}

const XYZOAT: [&str; 6] = ["X", "Y", "Z", "O", "A", "T"];
const JOINTS: [&str; 6] = ["J1", "J2", "J3", "J4", "J5", "J6"];
const LISTING_HEADER: [&str; 6] = ["X/#Jt1", "Y/#Jt2", "Z/#Jt3", "O/#Jt4", "A/#Jt5", "T/#Jt6"];

/// One column of printed values: a leading space always separates it from the
/// previous one, however wide the number.
fn col(s: &str) -> String {
    format!(" {s:>9}")
}

fn transformation_values(v: &[f64; 6]) -> String {
    v.iter().enumerate().map(|(k, x)| col(&if k < 3 { format!("{x:.2}") } else { format!("{x:.3}") })).collect()
}

fn joint_values(v: &[f64; 6]) -> String {
    v.iter().map(|x| col(&format!("{x:.3}"))).collect()
}

fn header(words: &[&str]) -> String {
    words.iter().map(|w| col(w)).collect()
}

fn trimmed(v: f64, decimals: usize) -> String {
    let s = format!("{v:.decimals$}");
    if s.contains('.') { s.trim_end_matches('0').trim_end_matches('.').to_string() } else { s }
}

impl Reply {
    /// The reply's output lines, each ended CR LF, and the prompt: the bytes a
    /// controller sends after the echo.
    pub fn format(&self) -> String {
        let lines: Vec<String> = match self {
            Reply::Ok => vec![],
            Reply::Error(e) => vec![e.to_string()],
            Reply::Where { location, joints } => vec![header(&XYZOAT), transformation_values(location), header(&JOINTS), joint_values(joints)],
            Reply::Tool(v) => vec![format!("Tool{}", header(&XYZOAT)), format!("    {}", transformation_values(v))],
            Reply::Signal(on) => vec![if *on { "-1".into() } else { "0".into() }],
            Reply::Listing(items) => {
                let mut out = vec![format!("{:10}{}", "", header(&LISTING_HEADER))];
                for item in items {
                    let values = if item.name.is_precision_point() { joint_values(&item.values) } else { transformation_values(&item.values) };
                    out.push(format!("{:<10}{values}", item.name.to_string()));
                }
                out
            }
            Reply::Status(s) => vec![
                format!("Power: {}", if s.power { "ON" } else { "OFF" }),
                format!("Calibrated: {}", if s.calibrated { "YES" } else { "NO" }),
                format!("Speed: {}", trimmed(s.speed, 2)),
                format!("Accuracy: {}", match s.accuracy {
                    Accuracy::Fine => "FINE",
                    Accuracy::Coarse => "COARSE",
                }),
                format!("Tool:{}", transformation_values(&s.tool).split_whitespace().fold(String::new(), |a, w| a + " " + w)),
                format!("Probe: {}", match s.probe {
                    ProbeState::Off => "OFF",
                    ProbeState::On => "ON",
                    ProbeState::Damaged => "DAMAGED",
                }),
                format!("Last error: {}", s.last_error.as_ref().map(ToString::to_string).unwrap_or_else(|| "none".into())),
            ]
            .into_iter()
            .chain(s.clock_s.map(|c| format!("Clock: {}", trimmed(c, 3))))
            .collect(),
        };
        let mut out = String::new();
        for l in lines {
            out.push_str(&l);
            out.push_str("\r\n");
        }
        out.push(PROMPT as char);
        out
    }

    /// Parses a complete reply given as bytes up to and including the prompt
    /// (or without it). Bytes after the prompt are an error: a reply ends there.
    pub fn parse(bytes: &[u8]) -> Result<Reply, ReplyError> {
        let mut p = ReplyParser::new();
        match p.feed(bytes) {
            Progress::Complete { consumed, reply } if consumed == bytes.len() => reply,
            Progress::Complete { consumed, .. } => Err(malformed(0, &String::from_utf8_lossy(&bytes[consumed..]), "bytes after the prompt")),
            Progress::Incomplete => parse_output(bytes),
        }
    }
}

/// The incremental, host-side reply parser: feed it the bytes that follow the
/// echo as they arrive; it answers [`Progress::Incomplete`] until the prompt.
/// Fed one byte at a time it gives what it gives for the whole reply.
#[derive(Debug, Clone)]
pub struct ReplyParser {
    buf: Vec<u8>,
    line_start: bool,
    limit: usize,
}

/// The state of a reply being read.
#[derive(Debug, Clone, PartialEq)]
pub enum Progress {
    /// No prompt yet; every byte fed was kept.
    Incomplete,
    /// The prompt came after `consumed` bytes of the last slice fed (the rest
    /// was not looked at); `reply` is what the output said.
    Complete { consumed: usize, reply: Result<Reply, ReplyError> },
}

impl Default for ReplyParser {
    fn default() -> Self {
        Self::new()
    }
}

impl ReplyParser {
    pub fn new() -> Self {
        Self::with_limit(MAX_REPLY)
    }

    /// A parser that gives up on a reply longer than `limit` bytes.
    pub fn with_limit(limit: usize) -> Self {
        ReplyParser { buf: Vec::new(), line_start: true, limit }
    }

    /// The bytes of the reply so far (for error messages).
    pub fn buffered(&self) -> &[u8] {
        &self.buf
    }

    /// Forgets a partial reply.
    pub fn reset(&mut self) {
        self.buf.clear();
        self.line_start = true;
    }

    pub fn feed(&mut self, bytes: &[u8]) -> Progress {
        for (k, &b) in bytes.iter().enumerate() {
            if self.line_start && b == PROMPT {
                let reply = parse_output(&self.buf);
                self.reset();
                return Progress::Complete { consumed: k + 1, reply };
            }
            if self.buf.len() >= self.limit {
                self.reset();
                return Progress::Complete { consumed: k + 1, reply: Err(ReplyError::TooLong { limit: self.limit }) };
            }
            self.buf.push(b);
            self.line_start = b == LF;
        }
        Progress::Incomplete
    }
}

/// Content parsing of the output lines (everything before the prompt).
fn parse_output(bytes: &[u8]) -> Result<Reply, ReplyError> {
    let mut lines: Vec<(usize, String)> = Vec::new();
    let mut pieces: Vec<&[u8]> = bytes.split(|b| *b == LF).collect();
    // Output ends with CR LF before the prompt, so the last piece is empty; an
    // unterminated last line is garbage the check below reports.
    if pieces.last().is_some_and(|p| p.is_empty()) {
        pieces.pop();
    }
    for (k, raw) in pieces.iter().enumerate() {
        let n = k + 1;
        let Some(body) = raw.strip_suffix(b"\r") else {
            return Err(malformed(n, &String::from_utf8_lossy(raw), "line not ended by CR LF"));
        };
        if let Some(b) = body.iter().find(|b| !(0x20..=0x7E).contains(*b) && **b != b'\t') {
            return Err(malformed(n, &String::from_utf8_lossy(body), format!("byte 0x{b:02X} is not printable ASCII")));
        }
        let text = String::from_utf8_lossy(body).trim().to_string();
        if !text.is_empty() {
            lines.push((n, text));
        }
    }
    let Some((n0, first)) = lines.first().cloned() else {
        return Ok(Reply::Ok);
    };
    let words0: Vec<&str> = first.split_whitespace().collect();
    if let Some(e) = ControllerError::from_line(&first) {
        if lines.len() > 1 {
            return Err(malformed(lines[1].0, &lines[1].1, "output after an error line"));
        }
        return Ok(Reply::Error(e));
    }
    if words0.first().is_some_and(|w| w.eq_ignore_ascii_case("Tool")) && words0.len() > 1 && !first.contains(':') {
        if lines.len() != 2 {
            return Err(malformed(n0, &first, "a TOOL block is a header and one value line"));
        }
        return section(&lines, 0, 1, &XYZOAT).map(Reply::Tool);
    }
    if words0.first() == Some(&LISTING_HEADER[0]) {
        return parse_listing(&lines);
    }
    if first.contains(':') {
        return parse_status(&lines).map(Reply::Status);
    }
    if lines.len() == 1 && words0.len() == 1 {
        return match words0[0] {
            "-1" => Ok(Reply::Signal(true)),
            "0" => Ok(Reply::Signal(false)),
            _ => Err(malformed(n0, &first, "a signal reads -1 or 0")),
        };
    }
    parse_where(&lines)
}

/// Values of a block whose header is `lines[h]` (after `skip` label words) and
/// whose values are on the next line, picked by the header's words.
fn section(lines: &[(usize, String)], h: usize, skip: usize, want: &[&str; 6]) -> Result<[f64; 6], ReplyError> {
    let (hn, htext) = &lines[h];
    let words: Vec<&str> = htext.split_whitespace().skip(skip).collect();
    let Some((vn, vtext)) = lines.get(h + 1) else {
        return Err(malformed(*hn, htext, "header without a value line"));
    };
    let values: Vec<&str> = vtext.split_whitespace().collect();
    if values.len() != words.len() {
        return Err(malformed(*vn, vtext, format!("{} values under {} header words", values.len(), words.len())));
    }
    let mut out = [0.0; 6];
    let mut decimals = [0usize; 6];
    for ((slot, places), w) in out.iter_mut().zip(decimals.iter_mut()).zip(want) {
        let k = words.iter().position(|x| x.eq_ignore_ascii_case(w)).ok_or_else(|| malformed(*hn, htext, format!("no column {w}")))?;
        *slot = reply_number(values[k]).ok_or_else(|| malformed(*vn, vtext, format!("column {w}: `{}` is not a number", values[k])))?;
        *places = values[k].split_once('.').map_or(0, |(_, d)| d.len());
    }
    // The controller prints every value of a group to the same decimals
    // (X Y Z, O A T, the joints: §2): a value with fewer lost a digit on the
    // line (`-74.145` → `-74.14`), which still parses and is off by less than
    // a reading's check against the controller's model can see.
    let groups: &[std::ops::Range<usize>] = if want == &XYZOAT { &[0..3, 3..6] } else { &[0..6] };
    for g in groups {
        let first = decimals[g.start];
        if let Some(k) = g.clone().find(|&k| decimals[k] != first) {
            return Err(malformed(*vn, vtext, format!("column {}: printed to {} decimals where column {} has {first}: a digit lost on the line", want[k], decimals[k], want[g.start])));
        }
    }
    Ok(out)
}

/// A printed number: the command grammar (sign, digits, decimals), nothing else;
/// f64's parser alone would also take `inf` and exponents.
fn reply_number(text: &str) -> Option<f64> {
    let mut cur = Cursor::new(text);
    let v = cur.number().ok()?;
    cur.at_end().then_some(v)
}

fn is_header(text: &str, want: &[&str; 6]) -> bool {
    let words: Vec<&str> = text.split_whitespace().collect();
    want.iter().all(|w| words.iter().any(|x| x.eq_ignore_ascii_case(w)))
}

fn parse_where(lines: &[(usize, String)]) -> Result<Reply, ReplyError> {
    let find = |want: &[&str; 6]| lines.iter().position(|(_, t)| is_header(t, want));
    let (Some(h1), Some(h2)) = (find(&XYZOAT), find(&JOINTS)) else {
        let (n, t) = &lines[0];
        return Err(malformed(*n, t, "not a reply the dialect defines (no X Y Z O A T and J1 … J6 headers)"));
    };
    if lines.len() != 4 {
        return Err(malformed(lines[0].0, &lines[0].1, format!("a WHERE block has 4 lines, got {}", lines.len())));
    }
    let location = section(lines, h1, 0, &XYZOAT)?;
    let joints = section(lines, h2, 0, &JOINTS)?;
    if h1 + 1 == h2 || h2 + 1 == h1 {
        return Err(malformed(lines[h1.max(h2)].0, &lines[h1.max(h2)].1, "header where a value line belongs"));
    }
    Ok(Reply::Where { location, joints })
}

fn parse_listing(lines: &[(usize, String)]) -> Result<Reply, ReplyError> {
    let (hn, htext) = &lines[0];
    if htext.split_whitespace().ne(LISTING_HEADER.iter().copied()) {
        return Err(malformed(*hn, htext, "listing header is not X/#Jt1 … T/#Jt6"));
    }
    let mut out = Vec::new();
    for (n, text) in &lines[1..] {
        let words: Vec<&str> = text.split_whitespace().collect();
        if words.len() != 7 {
            return Err(malformed(*n, text, "a listing line is a name and six values"));
        }
        let name = LocationName::parse(words[0]).map_err(|e| malformed(*n, text, e.to_string()))?;
        let mut values = [0.0; 6];
        for (slot, w) in values.iter_mut().zip(&words[1..]) {
            *slot = reply_number(w).ok_or_else(|| malformed(*n, text, format!("`{w}` is not a number")))?;
        }
        out.push(ListedLocation { name, values });
    }
    Ok(Reply::Listing(out))
}

fn parse_status(lines: &[(usize, String)]) -> Result<Status, ReplyError> {
    let mut power = None;
    let mut calibrated = None;
    let mut speed = None;
    let mut accuracy = None;
    let mut tool = None;
    let mut probe = None;
    let mut last_error = None;
    let mut clock_s = None;
    for (n, text) in lines {
        let Some((key, value)) = text.split_once(':') else {
            return Err(malformed(*n, text, "a STATUS line is `Key: value`"));
        };
        let value = value.trim();
        let bad = |what: &str| malformed(*n, text, format!("bad {what}"));
        let upper = value.to_ascii_uppercase();
        match key.trim().to_ascii_lowercase().as_str() {
            "power" => power = Some(yes_no(&upper, "ON", "OFF").ok_or_else(|| bad("power"))?),
            "calibrated" => calibrated = Some(yes_no(&upper, "YES", "NO").ok_or_else(|| bad("calibrated"))?),
            "speed" => speed = Some(reply_number(value).ok_or_else(|| bad("speed"))?),
            "accuracy" => {
                accuracy = Some(match upper.as_str() {
                    "FINE" => Accuracy::Fine,
                    "COARSE" => Accuracy::Coarse,
                    _ => return Err(bad("accuracy")),
                })
            }
            "tool" => {
                let words: Vec<f64> = value.split_whitespace().map(reply_number).collect::<Option<_>>().ok_or_else(|| bad("tool"))?;
                tool = Some(<[f64; 6]>::try_from(words).map_err(|_| bad("tool (six values)"))?);
            }
            "probe" => {
                probe = Some(match upper.as_str() {
                    "OFF" => ProbeState::Off,
                    "ON" => ProbeState::On,
                    "DAMAGED" => ProbeState::Damaged,
                    _ => return Err(bad("probe state")),
                })
            }
            "last error" => {
                last_error = Some(if upper == "NONE" { None } else { Some(ControllerError::from_line(value).ok_or_else(|| bad("last error"))?) });
            }
            "clock" => clock_s = Some(reply_number(value).filter(|c| *c >= 0.0).ok_or_else(|| bad("clock"))?),
            // Forward compatible: a controller may report more.
            _ => {}
        }
    }
    let missing = |k: &str| malformed(lines[0].0, &lines[0].1, format!("STATUS without `{k}`"));
    Ok(Status {
        power: power.ok_or_else(|| missing("Power"))?,
        calibrated: calibrated.ok_or_else(|| missing("Calibrated"))?,
        speed: speed.ok_or_else(|| missing("Speed"))?,
        accuracy: accuracy.ok_or_else(|| missing("Accuracy"))?,
        tool: tool.ok_or_else(|| missing("Tool"))?,
        probe: probe.ok_or_else(|| missing("Probe"))?,
        last_error: last_error.ok_or_else(|| missing("Last error"))?,
        clock_s,
    })
}

fn yes_no(v: &str, yes: &str, no: &str) -> Option<bool> {
    if v == yes {
        Some(true)
    } else if v == no {
        Some(false)
    } else {
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn where_block_of_the_spec_parses() {
        let text = "     X         Y         Z         O         A         T\r\n   604.19     56.15    570.73    42.991   104.348    51.261\r\n    J1        J2        J3        J4        J5        J6\r\n    0.000   -74.145   143.465    53.879    54.867    -0.005\r\n.";
        let r = Reply::parse(text.as_bytes()).unwrap();
        assert_eq!(r, Reply::Where { location: [604.19, 56.15, 570.73, 42.991, 104.348, 51.261], joints: [0.0, -74.145, 143.465, 53.879, 54.867, -0.005] });
    }

    /// A byte lost from a value's decimals still leaves a number, off by less
    /// than a check against the controller's model can see (`-74.145` →
    /// `-74.14`: 0.005°, 0.07 mm at the tool); its group's other values keep
    /// their decimals, so the block is refused and read again. Each of the
    /// twelve values, its last digit dropped.
    #[test]
    fn a_value_that_lost_a_decimal_is_refused() {
        let values = ["604.19", "56.15", "570.73", "42.991", "104.348", "51.261", "0.000", "-74.145", "143.465", "53.879", "54.867", "-0.005"];
        let block = |v: &[String]| format!("     X         Y         Z         O         A         T\r\n {}\r\n    J1        J2        J3        J4        J5        J6\r\n {}\r\n.", v[..6].join("  "), v[6..].join("  "));
        let clean: Vec<String> = values.iter().map(|s| s.to_string()).collect();
        assert!(Reply::parse(block(&clean).as_bytes()).is_ok());
        for k in 0..12 {
            let mut v = clean.clone();
            v[k].pop();
            let err = Reply::parse(block(&v).as_bytes()).unwrap_err();
            assert!(err.to_string().contains("decimals"), "value {k} `{}`: {err}", v[k]);
        }
        // V+ prints X Y Z to 3 decimals like its angles: a group is judged by itself.
        let vplus = "     X         Y         Z         O         A         T\r\n   604.187   56.152   570.727   42.991   104.348   51.261\r\n    J1        J2        J3        J4        J5        J6\r\n    0.000   -74.145   143.465    53.879    54.867    -0.005\r\n.";
        assert!(Reply::parse(vplus.as_bytes()).is_ok());
    }
}
