//! CMM sessions (thesis §4.4): touch points on the measuring cube for each pose,
//! with the robot's joint readings at that pose, as the CSV file of
//! `protocols/cmm.md`.
//!
//! Each pose's measured TOOL frame `T_a` is the cube's pose from its touch points
//! (Eq. 4.26–4.32, [`super::cube::cube_pose_from_faces`]: three or more points on
//! each of the n, s and o faces); the pose error against the model's `T_n` is
//! [`crate::kinematics::pose_error`] (Eq. 4.33–4.45), taken by
//! [`super::FullPoseProblem`]. Nothing here computes either a second time.

use crate::kinematics::{Joints, Pose};
use super::cube::{CubeFitError, CubeTouches, cube_pose_from_faces};
use nalgebra::Vector3;
use std::fmt::Write;
use std::path::Path;

/// The column header a session file must carry (after the `cube_side_mm` line).
pub const HEADER: &str = "pose,j1_deg,j2_deg,j3_deg,j4_deg,j5_deg,j6_deg,face,x_mm,y_mm,z_mm";

/// One of the three measured faces of the cube (Figure 4.6): `n` is the face
/// whose outward normal is the cube's x axis, `s` its y axis, `o` its z axis.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Face {
    N,
    S,
    O,
}

impl Face {
    pub const ALL: [Face; 3] = [Face::N, Face::S, Face::O];
    fn name(self) -> &'static str {
        match self {
            Face::N => "n",
            Face::S => "s",
            Face::O => "o",
        }
    }
    fn index(self) -> usize {
        match self {
            Face::N => 0,
            Face::S => 1,
            Face::O => 2,
        }
    }
}

/// One measured pose: the joint readings and the touch points per face, in the
/// order they were taken (world frame of the CMM, mm).
#[derive(Debug, Clone, PartialEq)]
pub struct CmmPose {
    pub id: String,
    /// The robot's joint readings, degrees (VAL II's convention).
    pub joints_deg: [f64; 6],
    /// Touch points on the n, s and o faces.
    pub faces: [Vec<Vector3<f64>>; 3],
}

impl CmmPose {
    pub fn joints_rad(&self) -> Joints {
        self.joints_deg.map(f64::to_radians)
    }

    /// The measured TOOL frame `T_a` (Eq. 4.26–4.32).
    pub fn measured_pose(&self, side_mm: f64) -> Result<Pose, CubeFitError> {
        cube_pose_from_faces([&self.faces[0], &self.faces[1], &self.faces[2]], side_mm)
    }

    /// A pose from the simulated CMM's three touches per face.
    pub fn from_touches(id: impl Into<String>, joints_deg: [f64; 6], t: &CubeTouches) -> Self {
        CmmPose { id: id.into(), joints_deg, faces: [t.n.to_vec(), t.s.to_vec(), t.o.to_vec()] }
    }
}

/// A CMM session: the cube's side and the poses.
#[derive(Debug, Clone, PartialEq)]
pub struct CmmSession {
    pub cube_side_mm: f64,
    pub poses: Vec<CmmPose>,
}

/// A session file that cannot be read, with the line (1-based) at fault.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CmmFileError {
    #[error("line {line}: {why}")]
    Line { line: usize, why: String },
    #[error("{path}: {why}")]
    Io { path: String, why: String },
}

fn at(line: usize, why: impl Into<String>) -> CmmFileError {
    CmmFileError::Line { line, why: why.into() }
}

fn number(field: &str, what: &str, line: usize) -> Result<f64, CmmFileError> {
    let v: f64 = field.trim().parse().map_err(|_| at(line, format!("{what}: {:?} is not a number", field.trim())))?;
    if !v.is_finite() {
        return Err(at(line, format!("{what}: {v} is not finite")));
    }
    Ok(v)
}

impl CmmSession {
    /// Parses a session file (format in `protocols/cmm.md`).
    pub fn parse(text: &str) -> Result<Self, CmmFileError> {
        let mut side: Option<f64> = None;
        let mut header_seen = false;
        let mut poses: Vec<CmmPose> = Vec::new();
        // Where each pose started, for errors about the whole pose.
        let mut starts: Vec<usize> = Vec::new();
        let mut last_line = 0;
        for (k, raw) in text.lines().enumerate() {
            let line = k + 1;
            last_line = line;
            let l = raw.trim();
            if l.is_empty() || l.starts_with('#') {
                continue;
            }
            let fields: Vec<&str> = l.split(',').map(str::trim).collect();
            if side.is_none() {
                if fields.len() != 2 || fields[0] != "cube_side_mm" {
                    return Err(at(line, format!("expected `cube_side_mm,<L>` first, found {l:?}")));
                }
                let v = number(fields[1], "cube_side_mm", line)?;
                if !(v > 0.0) {
                    return Err(at(line, format!("cube_side_mm must be positive, got {v}")));
                }
                side = Some(v);
                continue;
            }
            if !header_seen {
                if fields.join(",") != HEADER {
                    return Err(at(line, format!("expected the header `{HEADER}`, found {l:?}")));
                }
                header_seen = true;
                continue;
            }
            if fields.len() != 11 {
                return Err(at(line, format!("expected 11 fields ({HEADER}), found {}", fields.len())));
            }
            let id = fields[0];
            if id.is_empty() {
                return Err(at(line, "empty pose name"));
            }
            let mut joints = [0.0; 6];
            for (j, f) in fields[1..7].iter().enumerate() {
                joints[j] = number(f, &format!("j{}_deg", j + 1), line)?;
            }
            let face = match fields[7] {
                "n" => Face::N,
                "s" => Face::S,
                "o" => Face::O,
                other => return Err(at(line, format!("face {other:?}: expected n, s or o"))),
            };
            let p = Vector3::new(number(fields[8], "x_mm", line)?, number(fields[9], "y_mm", line)?, number(fields[10], "z_mm", line)?);
            match poses.last_mut() {
                Some(last) if last.id == id => {
                    if last.joints_deg != joints {
                        return Err(at(line, format!("pose {id}: joint readings differ from the pose's first line ({})", starts.last().copied().unwrap_or(line))));
                    }
                    last.faces[face.index()].push(p);
                }
                _ => {
                    if poses.iter().any(|q| q.id == id) {
                        return Err(at(line, format!("pose {id} appears again after other poses: a pose's lines must be together")));
                    }
                    if let Some(prev) = poses.last() {
                        check_pose(prev, *starts.last().expect("a start per pose"))?;
                    }
                    let mut faces: [Vec<Vector3<f64>>; 3] = Default::default();
                    faces[face.index()].push(p);
                    poses.push(CmmPose { id: id.to_string(), joints_deg: joints, faces });
                    starts.push(line);
                }
            }
        }
        let Some(cube_side_mm) = side else { return Err(at(last_line.max(1), "no `cube_side_mm,<L>` line")) };
        if !header_seen {
            return Err(at(last_line.max(1), format!("no header line `{HEADER}`")));
        }
        if let (Some(prev), Some(&start)) = (poses.last(), starts.last()) {
            check_pose(prev, start)?;
        }
        if poses.is_empty() {
            return Err(at(last_line.max(1), "the session has no poses"));
        }
        // Touch points that cannot give a pose (collinear, left-handed) name the
        // pose's first line.
        for (p, &start) in poses.iter().zip(&starts) {
            p.measured_pose(cube_side_mm).map_err(|e| at(start, format!("pose {}: {e}", p.id)))?;
        }
        Ok(CmmSession { cube_side_mm, poses })
    }

    /// Reads a session file.
    pub fn read(path: &Path) -> Result<Self, CmmFileError> {
        let text = std::fs::read_to_string(path).map_err(|e| CmmFileError::Io { path: path.display().to_string(), why: e.to_string() })?;
        Self::parse(&text).map_err(|e| match e {
            CmmFileError::Line { line, why } => CmmFileError::Io { path: path.display().to_string(), why: format!("line {line}: {why}") },
            other => other,
        })
    }

    /// The session as a file (full `f64` precision: writing and reading it back
    /// gives the same session).
    pub fn to_csv(&self) -> String {
        let mut s = String::from("# probecal CMM session (protocols/cmm.md)\n");
        let _ = writeln!(s, "cube_side_mm,{}", self.cube_side_mm);
        let _ = writeln!(s, "{HEADER}");
        for p in &self.poses {
            let j = p.joints_deg.map(|v| v.to_string()).join(",");
            for face in Face::ALL {
                for r in &p.faces[face.index()] {
                    let _ = writeln!(s, "{},{j},{},{},{},{}", p.id, face.name(), r.x, r.y, r.z);
                }
            }
        }
        s
    }

    /// `(joints, T_a)` for each pose: the measurements of
    /// [`super::FullPoseProblem`], in the CMM's world frame.
    pub fn measurements(&self) -> Result<Vec<(Joints, Pose)>, CubeFitError> {
        self.poses.iter().map(|p| Ok((p.joints_rad(), p.measured_pose(self.cube_side_mm)?))).collect()
    }
}

fn check_pose(p: &CmmPose, start: usize) -> Result<(), CmmFileError> {
    for face in Face::ALL {
        let n = p.faces[face.index()].len();
        if n < 3 {
            return Err(at(start, format!("pose {}: face {} has {n} touch point(s); Eq. 4.26–4.28 need at least three", p.id, face.name())));
        }
    }
    Ok(())
}

/// Measurements in the world frame re-expressed in another frame whose pose in
/// the world is `frame`: `frame⁻¹ · T_a`. With `frame` the nominal `BOFF` this is
/// the conversion of §4.5 of CMM readings into D-H frame 0 for the standard model,
/// which takes the base as exactly located.
pub fn in_frame(measurements: &[(Joints, Pose)], frame: &Pose) -> Vec<(Joints, Pose)> {
    let inv = frame.inverse();
    measurements.iter().map(|(q, t)| (*q, inv * t)).collect()
}
