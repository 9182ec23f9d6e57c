//! VAL II location listings (`../shared/reference/val2.md`, the thesis's recorded
//! listing): one location a line, `name X Y Z O A T` for a transformation and
//! `#name J1 … J6` for a precision point, under a column header such as
//! `X/#Jt1 Y/#Jt2 Z/#Jt3 O/#Jt4 A/#Jt5 T/#Jt6`; `;` starts a comment. Names are
//! VAL variable names, array elements included (`loc[7]`, `#loc[7]`).
//!
//! A listing that records each location both ways — `loc[7]` and `#loc[7]` taken
//! at the same posture — lets the model be checked against the controller: the
//! pairs are what [`Listing::pairs`] returns. Parsing is strict about what a line
//! says (a malformed line is an error naming its line number and the fault) and
//! lenient about what is missing (a location without its partner is reported,
//! not fatal). A number no PUMA 560 location can hold ([`PLAUSIBLE`]) is a
//! malformed line too, and a token quoted in an error is cut to [`ECHO_CHARS`]
//! characters, so a corrupt file cannot flood the terminal.
//!
//! [`check`] compares each pair with a model (the model's location from the
//! joints against the listed one), and [`fit_tool_translation`] estimates the
//! controller's TOOL translation from the pairs by linear least squares: the tool
//! point is `p = p6(q) + R6(q) · t`, linear in t.

use super::robot::{Robot, Tool};
use super::val2::{JointsDeg, Location};
use nalgebra::{Matrix3, Vector3};
use serde::Serialize;
use std::collections::HashMap;
use std::fmt::Write as _;

/// What a listing line holds.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Value {
    /// X Y Z (mm) O A T (degrees).
    Transformation(Location),
    /// Six joint readings (degrees).
    PrecisionPoint(JointsDeg),
}

/// One location of a listing. `name` is without the `#` of a precision point.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Entry {
    pub name: String,
    /// 1-based line number in the listing.
    pub line: usize,
    pub value: Value,
}

/// A parsed listing, in file order.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct Listing {
    pub entries: Vec<Entry>,
}

/// A transformation and the precision point of the same name.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Pair {
    pub name: String,
    pub location: Location,
    pub joints: JointsDeg,
    pub location_line: usize,
    pub joints_line: usize,
}

/// A location whose partner is missing.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Unpaired {
    /// As listed: `#name` for a precision point.
    pub name: String,
    pub line: usize,
    /// What is missing, for the report: "no #loc[3]" or "no loc[3]".
    pub missing: String,
}

#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct Pairing {
    pub pairs: Vec<Pair>,
    pub unpaired: Vec<Unpaired>,
}

/// A malformed listing line.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("line {line}: {fault}")]
pub struct ListingError {
    pub line: usize,
    pub fault: Fault,
}

/// What was wrong with a line.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum Fault {
    #[error("{name:?} is not a location name (a letter, then letters, digits, '.' or '_', optionally an index such as [7]; '#' for a precision point)")]
    BadName { name: String },
    #[error("{name} needs 6 values ({fields}), found {found}")]
    WrongCount { name: String, fields: &'static str, found: usize },
    #[error("{name}: {field} is {text:?}, not a number")]
    NotANumber { name: String, field: &'static str, text: String },
    #[error("{name} is listed twice (first on line {first_line})")]
    Duplicate { name: String, first_line: usize },
    #[error("{name}: {field} is {text}, beyond the plausible {limit} of a PUMA 560 listing")]
    OutOfRange { name: String, field: &'static str, text: String, limit: String },
}

/// The largest magnitudes a listing's values may have.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlausibleRange {
    /// Each of X, Y, Z (mm).
    pub cartesian_mm: f64,
    /// Each of O, A, T and of the joint readings (degrees).
    pub angle_deg: f64,
}

/// What a PUMA 560 listing can hold. The arm reaches about 1.24 m from D-H
/// frame 0 with the probe (d2 = 149.09 mm sideways; a2 + √(a3² + d4²) = 865.4 mm
/// to the wrist; d6 + the probe's 302.34 mm beyond it, Table 5.1); 5 m leaves
/// room for any TOOL the arm can carry and a BASE that moves the world frame a
/// few metres, and a value beyond it is a corrupt file, not a location. VAL II
/// prints O and T in (−180°, 180°] and A and the joints within the joint ranges
/// (the widest is J6's ±266°): one turn either way covers a listing written by
/// any convention, and keeps a value whose sine and cosine would be noise.
pub const PLAUSIBLE: PlausibleRange = PlausibleRange { cartesian_mm: 5000.0, angle_deg: 360.0 };

/// How many characters of a token an error message quotes; longer tokens are
/// cut there and their length in bytes is said instead.
pub const ECHO_CHARS: usize = 40;

/// A token as an error message quotes it: whole up to [`ECHO_CHARS`]
/// characters, else its first [`ECHO_CHARS`] and its length.
pub fn echo(token: &str) -> String {
    match token.char_indices().nth(ECHO_CHARS) {
        None => token.to_string(),
        Some((cut, _)) => format!("{}… ({} bytes)", &token[..cut], token.len()),
    }
}

/// A number as an error message quotes it: in full below a million, in
/// exponent form beyond (1e308 written out is 309 digits).
pub fn echo_number(v: f64) -> String {
    if v.abs() >= 1e6 { format!("{v:e}") } else { format!("{v}") }
}

/// The names of a location's six numbers, as VAL II prints them.
pub const TRANSFORMATION_FIELDS: [&str; 6] = ["X", "Y", "Z", "O", "A", "T"];
const JOINT_FIELDS: [&str; 6] = ["J1", "J2", "J3", "J4", "J5", "J6"];

/// The column header the thesis's listing prints.
pub const HEADER: &str = "X/#Jt1 Y/#Jt2 Z/#Jt3 O/#Jt4 A/#Jt5 T/#Jt6";

/// A header line is made of column titles only: the combined `X/#Jt1` form or
/// the separate `X … T`, `J1 … J6`, `#Jt1 … #Jt6` words.
fn is_header(tokens: &[&str]) -> bool {
    let title = |t: &str| {
        let t = t.to_ascii_uppercase();
        TRANSFORMATION_FIELDS.contains(&t.as_str())
            || (1..=6)
                .any(|i| t == format!("J{i}") || t == format!("#JT{i}") || t == format!("JT{i}") || t == format!("{}/#JT{i}", TRANSFORMATION_FIELDS[i - 1]))
    };
    !tokens.is_empty() && tokens.iter().all(|t| title(t))
}

/// A VAL variable name: a letter, then letters, digits, '.' or '_', optionally an
/// array index of digits in brackets.
fn is_name(name: &str) -> bool {
    let (base, index) = match name.find('[') {
        Some(i) => (&name[..i], Some(&name[i..])),
        None => (name, None),
    };
    let mut chars = base.chars();
    let base_ok = chars.next().is_some_and(|c| c.is_ascii_alphabetic()) && chars.all(|c| c.is_ascii_alphanumeric() || c == '.' || c == '_');
    let index_ok = index.is_none_or(|ix| ix.len() > 2 && ix.ends_with(']') && ix[1..ix.len() - 1].chars().all(|c| c.is_ascii_digit()));
    base_ok && index_ok
}

impl Listing {
    /// Parses a listing. Blank lines, comments, header lines and a bare `.` (the
    /// monitor prompt, when the text is a captured `LISTL`) are skipped.
    pub fn parse(text: &str) -> Result<Listing, ListingError> {
        // A UTF-8 byte-order mark (an editor on Windows) is not a name.
        let text = text.strip_prefix('\u{feff}').unwrap_or(text);
        let mut entries = Vec::new();
        let mut seen: HashMap<String, usize> = HashMap::new();
        for (i, raw) in text.lines().enumerate() {
            let line = i + 1;
            let content = raw.split(';').next().unwrap_or("").trim();
            let tokens: Vec<&str> = content.split_whitespace().collect();
            if tokens.is_empty() || tokens == ["."] || is_header(&tokens) {
                continue;
            }
            let err = |fault| ListingError { line, fault };
            let listed = tokens[0];
            let (name, precision) = match listed.strip_prefix('#') {
                Some(n) => (n, true),
                None => (listed, false),
            };
            if !is_name(name) {
                return Err(err(Fault::BadName { name: echo(listed) }));
            }
            let fields = if precision { JOINT_FIELDS } else { TRANSFORMATION_FIELDS };
            let values = &tokens[1..];
            if values.len() != 6 {
                return Err(err(Fault::WrongCount {
                    name: echo(listed),
                    fields: if precision { "J1 … J6" } else { "X Y Z O A T" },
                    found: values.len(),
                }));
            }
            let mut v = [0.0; 6];
            for (k, text) in values.iter().enumerate() {
                let number = text
                    .parse::<f64>()
                    .ok()
                    .filter(|x| x.is_finite())
                    .ok_or_else(|| err(Fault::NotANumber { name: echo(listed), field: fields[k], text: echo(text) }))?;
                let (limit, unit) = if !precision && k < 3 { (PLAUSIBLE.cartesian_mm, " mm") } else { (PLAUSIBLE.angle_deg, "°") };
                if number.abs() > limit {
                    return Err(err(Fault::OutOfRange { name: echo(listed), field: fields[k], text: echo(text), limit: format!("±{limit}{unit}") }));
                }
                v[k] = number;
            }
            if let Some(&first_line) = seen.get(listed) {
                return Err(err(Fault::Duplicate { name: echo(listed), first_line }));
            }
            seen.insert(listed.to_string(), line);
            let value = if precision { Value::PrecisionPoint(JointsDeg(v)) } else { Value::Transformation(Location::from_values(v)) };
            entries.push(Entry { name: name.to_string(), line, value });
        }
        Ok(Listing { entries })
    }

    /// Pairs each transformation with the precision point of the same name, in the
    /// order the transformations are listed; the rest are reported as unpaired.
    pub fn pairs(&self) -> Pairing {
        let joints: HashMap<&str, &Entry> = self.entries.iter().filter(|e| matches!(e.value, Value::PrecisionPoint(_))).map(|e| (e.name.as_str(), e)).collect();
        let locations: HashMap<&str, &Entry> =
            self.entries.iter().filter(|e| matches!(e.value, Value::Transformation(_))).map(|e| (e.name.as_str(), e)).collect();
        let mut out = Pairing::default();
        for e in &self.entries {
            match e.value {
                Value::Transformation(location) => match joints.get(e.name.as_str()) {
                    Some(j) => {
                        let Value::PrecisionPoint(jd) = j.value else { unreachable!("filtered above") };
                        out.pairs.push(Pair { name: e.name.clone(), location, joints: jd, location_line: e.line, joints_line: j.line });
                    }
                    None => out.unpaired.push(Unpaired { name: e.name.clone(), line: e.line, missing: format!("no #{}", e.name) }),
                },
                Value::PrecisionPoint(_) => {
                    if !locations.contains_key(e.name.as_str()) {
                        out.unpaired.push(Unpaired { name: format!("#{}", e.name), line: e.line, missing: format!("no {}", e.name) });
                    }
                }
            }
        }
        out.unpaired.sort_by_key(|u| u.line);
        out
    }

    /// The listing as the controller prints it: the header, then one location a
    /// line at print resolution, each line of `comments` first as a `;` comment.
    pub fn to_text(&self, comments: &[String]) -> String {
        let mut s = String::new();
        for c in comments {
            let _ = writeln!(s, "; {c}");
        }
        let width = self.entries.iter().map(|e| e.name.len() + 1).max().unwrap_or(4).max(4);
        let _ = writeln!(s, "{:width$} {HEADER}", "");
        for e in &self.entries {
            let (name, values) = match &e.value {
                Value::Transformation(l) => (e.name.clone(), l.to_string()),
                Value::PrecisionPoint(j) => (format!("#{}", e.name), j.to_string()),
            };
            let _ = writeln!(s, "{name:width$} {values}");
        }
        s
    }
}

/// How far the model's location for one pair's joints is from the listed one.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Discrepancy {
    pub name: String,
    /// Listed minus model, world axes (mm).
    pub dp_mm: [f64; 3],
    pub position_mm: f64,
    /// The rotation between the listed and the model's orientation (degrees).
    pub orientation_deg: f64,
}

/// Discrepancies of a listing against a model, with their RMS and maximum.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ListingCheck {
    pub per_pair: Vec<Discrepancy>,
    pub position_rms_mm: f64,
    pub position_max_mm: f64,
    pub position_max_at: String,
    pub orientation_rms_deg: f64,
    pub orientation_max_deg: f64,
    pub orientation_max_at: String,
}

/// Compares every pair with `robot`'s location for the pair's joints.
pub fn check(robot: &Robot, pairs: &[Pair]) -> ListingCheck {
    let per_pair: Vec<Discrepancy> = pairs
        .iter()
        .map(|p| {
            let model = robot.fk(&p.joints.to_rad());
            let listed = p.location.to_pose();
            let dp = listed.translation.vector - model.translation.vector;
            Discrepancy {
                name: p.name.clone(),
                dp_mm: [dp.x, dp.y, dp.z],
                position_mm: dp.norm(),
                orientation_deg: listed.rotation.angle_to(&model.rotation).to_degrees(),
            }
        })
        .collect();
    let rms = |f: fn(&Discrepancy) -> f64| (per_pair.iter().map(|d| f(d).powi(2)).sum::<f64>() / per_pair.len().max(1) as f64).sqrt();
    let max = |f: fn(&Discrepancy) -> f64| per_pair.iter().max_by(|a, b| f(a).total_cmp(&f(b))).map(|d| (f(d), d.name.clone())).unwrap_or((0.0, String::new()));
    let (position_max_mm, position_max_at) = max(|d| d.position_mm);
    let (orientation_max_deg, orientation_max_at) = max(|d| d.orientation_deg);
    ListingCheck {
        position_rms_mm: rms(|d| d.position_mm),
        orientation_rms_deg: rms(|d| d.orientation_deg),
        per_pair,
        position_max_mm,
        position_max_at,
        orientation_max_deg,
        orientation_max_at,
    }
}

/// The TOOL translation that best explains a listing's positions.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ToolFit {
    /// Tool translation in frame-6 axes (mm).
    pub translation_mm: [f64; 3],
    /// One standard deviation of each component (mm), from the residual covariance
    /// `σ² (AᵀA)⁻¹` with `σ² = RSS / (3n − 3)`.
    pub std_mm: [f64; 3],
    /// RMS of the 3n position residuals after the fit (mm).
    pub residual_rms_mm: f64,
    pub pairs: usize,
}

impl ToolFit {
    pub fn tool(&self) -> Tool {
        let [x, y, z] = self.translation_mm;
        Tool::offset(x, y, z)
    }
}

/// Too few pairs to fit a tool and say how uncertain it is.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error(
    "fitting the TOOL translation needs at least 2 pairs of name and #name (3 unknowns, and residuals left to estimate the uncertainty); the listing has {pairs}"
)]
pub struct TooFewPairs {
    pub pairs: usize,
}

/// Least-squares TOOL translation: minimises Σ |p_listed − p6(q) − R6(q) · t|²
/// over t, keeping `robot`'s tool rotation: the TOOL transform is
/// `Trans(t) · Rot(…)`, so its rotation does not move the tool point.
pub fn fit_tool_translation(robot: &Robot, pairs: &[Pair]) -> Result<ToolFit, TooFewPairs> {
    let n = pairs.len();
    if n < 2 {
        return Err(TooFewPairs { pairs: n });
    }
    let rows: Vec<(Matrix3<f64>, Vector3<f64>)> = pairs
        .iter()
        .map(|p| {
            let flange = robot.flange(&p.joints.to_rad());
            let r6 = flange.rotation.to_rotation_matrix().into_inner();
            let listed = Vector3::new(p.location.x, p.location.y, p.location.z);
            (r6, listed - flange.translation.vector)
        })
        .collect();
    let (ata, atb) = rows.iter().fold((Matrix3::zeros(), Vector3::zeros()), |(m, v), (a, b)| (m + a.transpose() * a, v + a.transpose() * b));
    // Every R6 is a rotation, so AᵀA = n·I: always invertible.
    let inv = ata.try_inverse().expect("AᵀA = n I for rotations");
    let t = inv * atb;
    let rss: f64 = rows.iter().map(|(a, b)| (b - a * t).norm_squared()).sum();
    let sigma2 = rss / (3 * n - 3) as f64;
    Ok(ToolFit {
        translation_mm: [t.x, t.y, t.z],
        std_mm: std::array::from_fn(|i| (sigma2 * inv[(i, i)]).sqrt()),
        residual_rms_mm: (rss / (3 * n) as f64).sqrt(),
        pairs: n,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// loc[7] is the real V+ `WHERE` of `../shared/reference/val2.md`. V+ prints
    /// yaw, pitch, roll (42.991, 104.348, 51.261), a plain Z-Y-Z `Rz(y)·Ry(p)·Rz(r)`;
    /// as VAL II's O A T the same rotation is (y + 90°, p − 90°, r), which is what
    /// the line holds. Read as O A T unconverted, the V+ angles would name a
    /// rotation 120° away (tested in `tests/it/val2_convention.rs`).
    const SAMPLE: &str = "\
; V+ WHERE, its y p r converted to O A T
        X/#Jt1 Y/#Jt2 Z/#Jt3 O/#Jt4 A/#Jt5 T/#Jt6
loc[7]   604.19  56.15  570.73  132.991 14.348 51.261   ; trailing comment
#loc[7]  0.000 -74.145 143.465 53.879 54.867 -0.005
#loc[8]  1 2 3 4 5 6
home.1 0 0 0 0 90 0
.
";

    #[test]
    fn parses_transformations_precision_points_and_pairs() {
        let l = Listing::parse(SAMPLE).unwrap();
        assert_eq!(l.entries.len(), 4);
        assert_eq!(l.entries[0].line, 3);
        assert_eq!(l.entries[0].value, Value::Transformation(Location::new(604.19, 56.15, 570.73, 132.991, 14.348, 51.261)));
        assert_eq!(l.entries[1].value, Value::PrecisionPoint(JointsDeg([0.0, -74.145, 143.465, 53.879, 54.867, -0.005])));
        let p = l.pairs();
        assert_eq!(p.pairs.len(), 1);
        assert_eq!((p.pairs[0].name.as_str(), p.pairs[0].location_line, p.pairs[0].joints_line), ("loc[7]", 3, 4));
        let unpaired: Vec<_> = p.unpaired.iter().map(|u| (u.name.as_str(), u.line, u.missing.as_str())).collect();
        assert_eq!(unpaired, [("#loc[8]", 5, "no loc[8]"), ("home.1", 6, "no #home.1")]);
        // The same listing saved with a byte-order mark reads the same.
        assert_eq!(Listing::parse(&format!("\u{feff}{SAMPLE}")).unwrap(), l);
    }

    #[test]
    fn malformed_lines_name_their_line_and_fault() {
        let cases = [
            ("a 1 2 3 4 5\n", "line 1: a needs 6 values (X Y Z O A T), found 5"),
            ("; c\n#p 1 2 3 4 5 6 7\n", "line 2: #p needs 6 values (J1 … J6), found 7"),
            ("\n\nloc[2] 1 2 x 4 5 6\n", "line 3: loc[2]: Z is \"x\", not a number"),
            ("#q 1 2 3 4 nan 6\n", "line 1: #q: J5 is \"nan\", not a number"),
            (
                "7up 1 2 3 4 5 6\n",
                "line 1: \"7up\" is not a location name (a letter, then letters, digits, '.' or '_', optionally an index such as [7]; '#' for a precision point)",
            ),
            (
                "loc[x] 1 2 3 4 5 6\n",
                "line 1: \"loc[x]\" is not a location name (a letter, then letters, digits, '.' or '_', optionally an index such as [7]; '#' for a precision point)",
            ),
            ("p 1 2 3 4 5 6\n#p 1 2 3 4 5 6\np 1 2 3 4 5 6\n", "line 3: p is listed twice (first on line 1)"),
            ("loc[2] 1e300 0 0 0 0 0\n", "line 1: loc[2]: X is 1e300, beyond the plausible ±5000 mm of a PUMA 560 listing"),
            ("p 0 0 -5000.01 0 0 0\n", "line 1: p: Z is -5000.01, beyond the plausible ±5000 mm of a PUMA 560 listing"),
            ("p 0 0 0 0 0 361\n", "line 1: p: T is 361, beyond the plausible ±360° of a PUMA 560 listing"),
            ("#p 0 0 0 -400 0 0\n", "line 1: #p: J4 is -400, beyond the plausible ±360° of a PUMA 560 listing"),
        ];
        for (text, message) in cases {
            assert_eq!(Listing::parse(text).unwrap_err().to_string(), message, "{text:?}");
        }
    }

    /// The limits themselves are values a listing may hold.
    #[test]
    fn values_at_the_limits_are_accepted() {
        let l = Listing::parse("p 5000 -5000 0 360 -360 0\n#p 360 -360 0 0 0 0\n").unwrap();
        assert_eq!(l.entries.len(), 2);
    }

    /// Tokens longer than `ECHO_CHARS` characters are cut at a character
    /// boundary (multi-byte ones included) and their length is said.
    #[test]
    fn long_tokens_are_cut_in_messages() {
        assert_eq!(echo("short"), "short");
        let exact = "x".repeat(ECHO_CHARS);
        assert_eq!(echo(&exact), exact);
        let long = "é".repeat(ECHO_CHARS + 5);
        assert_eq!(echo(&long), format!("{}… ({} bytes)", "é".repeat(ECHO_CHARS), 2 * (ECHO_CHARS + 5)));
        let token = "1".repeat(100_000) + "x";
        let e = Listing::parse(&format!("p 1 {token} 3 4 5 6\n")).unwrap_err().to_string();
        assert_eq!(e, format!("line 1: p: Y is \"{}… (100001 bytes)\", not a number", "1".repeat(ECHO_CHARS)));
        let e = Listing::parse(&format!("{token} 1 2 3 4 5 6\n")).unwrap_err().to_string();
        assert!(e.len() < 300 && e.contains("(100001 bytes)"), "{e}");
    }

    /// On exact data (no print rounding) the fit returns the TOOL the locations
    /// were made with, with zero residual and zero uncertainty, and the check
    /// against the fitted tool finds nothing.
    #[test]
    fn tool_fit_is_exact_on_exact_data() {
        use crate::kinematics::presets::puma560_probe;
        let truth = puma560_probe().with_tool(Tool::offset(3.0, -2.0, 250.0));
        let postures = [[10.0, -40.0, 150.0, 20.0, 35.0, -60.0], [-35.0, -100.0, 60.0, -80.0, -50.0, 120.0], [70.0, -20.0, 190.0, 140.0, 80.0, 10.0]];
        let pairs: Vec<Pair> = postures
            .iter()
            .enumerate()
            .map(|(i, d)| {
                let joints = JointsDeg(*d);
                Pair { name: format!("p{i}"), location: Location::from_pose(&truth.fk(&joints.to_rad())), joints, location_line: 0, joints_line: 0 }
            })
            .collect();
        let model = puma560_probe();
        let fit = fit_tool_translation(&model, &pairs).unwrap();
        for (got, want) in fit.translation_mm.iter().zip([3.0, -2.0, 250.0]) {
            assert!((got - want).abs() < 1e-9, "{fit:?}");
        }
        assert!(fit.std_mm.iter().all(|s| *s < 1e-9) && fit.residual_rms_mm < 1e-9, "{fit:?}");
        let c = check(&model.clone().with_tool(fit.tool()), &pairs);
        assert!(c.position_max_mm < 1e-9 && c.orientation_max_deg < 1e-9, "{c:?}");
        assert_eq!(fit_tool_translation(&model, &pairs[..1]).unwrap_err(), TooFewPairs { pairs: 1 });
    }

    /// What `to_text` prints, `parse` reads back (at print resolution).
    #[test]
    fn printed_listing_parses_back() {
        let l = Listing::parse(SAMPLE).unwrap();
        let text = l.to_text(&["made by a test".into()]);
        assert!(text.starts_with("; made by a test\n"));
        let back = Listing::parse(&text).unwrap();
        assert_eq!(back.entries.iter().map(|e| e.value).collect::<Vec<_>>(), l.entries.iter().map(|e| e.value).collect::<Vec<_>>());
    }
}
