//! What plane data cannot see (`val2.md`, "Misprints"): motions of the
//! whole arm that map every constraint onto itself, so no residual of Eq. 5.9
//! changes — a shift along z0 (Δd1) and a uniform scale of the arm for aligned
//! planes, and for planes of unknown orientation also a rotation about z0 (Δθ1).
//!
//! They are found from the data, in two steps. First, which rigid or similarity
//! motions of the base frame the parameter set can represent: the parameter
//! direction `v` whose tip displacements `J_l v` (position rows of the special
//! Jacobian at every touch) reproduce the motion's displacement field exactly.
//! Second, which of those the constraints cannot see: `H v` must be a multiple of
//! `ΔX`. (A rigid motion leaves every residual unchanged, `H v = 0`; a uniform
//! scale multiplies every residual by the same factor, `H v = k ΔX`. That is why
//! the scale direction is invisible only where the residual vanishes, and why a
//! plain least-squares step slides towards an arm of zero size: `Δρ = −v_scale`
//! zeroes the linearised residual exactly.)
//!
//! The identifier leaves these directions at their nominal values, and the
//! numerical rank of what remains (singular values, [`Identifiability`]) catches
//! any further deficiency such as the parallel-axis singularity of the standard
//! D-H model.
//!
//! [`Identifiability`]: crate::kinematics::Identifiability

use super::system::LinearSystem;
use crate::kinematics::{ParamSet, ParamVector};
use nalgebra::{DMatrix, DVector, Vector3};
use serde::{Deserialize, Serialize};

/// A motion of the whole arm relative to the base frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Motion {
    ShiftX,
    ShiftY,
    ShiftZ,
    RotationX,
    RotationY,
    RotationZ,
    Scale,
}

impl Motion {
    pub const ALL: [Motion; 7] = [Motion::ShiftX, Motion::ShiftY, Motion::ShiftZ, Motion::RotationX, Motion::RotationY, Motion::RotationZ, Motion::Scale];

    pub fn describe(self) -> &'static str {
        match self {
            Motion::ShiftX => "shift of every tip along x0",
            Motion::ShiftY => "shift of every tip along y0",
            Motion::ShiftZ => "shift of every tip along z0",
            Motion::RotationX => "rotation of the arm about x0",
            Motion::RotationY => "rotation of the arm about y0",
            Motion::RotationZ => "rotation of the arm about z0",
            Motion::Scale => "uniform scale of the arm about the base origin",
        }
    }

    /// The amount the report quotes the motion's effect for, and its unit.
    pub fn report_unit(self) -> (f64, &'static str) {
        match self {
            Motion::ShiftX | Motion::ShiftY | Motion::ShiftZ => (1.0, "1 mm"),
            Motion::RotationX | Motion::RotationY | Motion::RotationZ => (1e-3, "1 mrad"),
            Motion::Scale => (1e-4, "100 ppm"),
        }
    }

    /// The displacement of point `p` per unit of the motion.
    fn field(self, p: &Vector3<f64>) -> Vector3<f64> {
        match self {
            Motion::ShiftX => Vector3::x(),
            Motion::ShiftY => Vector3::y(),
            Motion::ShiftZ => Vector3::z(),
            Motion::RotationX => Vector3::x().cross(p),
            Motion::RotationY => Vector3::y().cross(p),
            Motion::RotationZ => Vector3::z().cross(p),
            Motion::Scale => *p,
        }
    }
}

/// A motion the data cannot see, as the parameters express it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct UnseenMotion {
    pub motion: Motion,
    pub description: String,
    /// The parameter errors that produce one unit of the motion (1 mm, 1 rad, or a
    /// scale factor of 1 + 1).
    pub direction: ParamVector,
    /// The largest tip displacement over the touches for the report unit
    /// ([`Motion::report_unit`]), mm.
    pub max_tip_displacement_mm: f64,
    pub report_unit: String,
    /// How far the constraints are from seeing it (0: not at all).
    pub visibility: f64,
}

impl UnseenMotion {
    /// The leading terms of the parameter combination, e.g. `+1.000·d1`.
    pub fn combination(&self) -> String {
        let max = self.direction.values.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        let (unit, _) = self.motion.report_unit();
        self.direction
            .iter()
            .filter(|(_, v)| v.abs() > 1e-3 * max)
            .map(|(id, v)| format!("{:+.4}{}·{id}", v * unit, id.unit()))
            .collect::<Vec<_>>()
            .join(" ")
    }
}

/// A representable motion must be reproduced to this fraction of its field.
const REPRESENTABLE: f64 = 1e-6;
/// A motion is invisible if `H v` differs from a multiple of `ΔX` by at most
/// this fraction of what a generic motion of its size would give. Exact invariances give rounding (≈1e-13);
/// a visible motion gives order one.
const INVISIBLE: f64 = 1e-7;

/// The motions of the arm the system `sys` cannot see, judged with the tip
/// positions and Jacobians the linearisation left in `sys`.
pub fn unseen_motions(set: &ParamSet, sys: &LinearSystem) -> Vec<UnseenMotion> {
    let n = set.len();
    if sys.tips.is_empty() {
        return Vec::new();
    }
    // Stack the position Jacobians (A, 3m × n) and the motions' displacement
    // fields (F, 3m × 7); one SVD of A gives every motion's representation. An exact
    // representation holds at every touch, so a sample of the touches decides it
    // as well as all of them, provided it has rows to spare over the unknowns.
    let stride = (sys.tips.len() / (2 * n).div_ceil(3).max(1)).clamp(1, 8);
    let rows = 3 * sys.tips.len().div_ceil(stride);
    let mut a = DMatrix::<f64>::zeros(rows, n);
    let mut f = DMatrix::<f64>::zeros(rows, Motion::ALL.len());
    for (l, t) in (0..sys.tips.len()).step_by(stride).enumerate() {
        a.fixed_rows_mut::<3>(3 * l).copy_from(&sys.tip_jacobian(t));
        for (k, m) in Motion::ALL.iter().enumerate() {
            f.fixed_view_mut::<3, 1>(3 * l, k).copy_from(&m.field(&sys.tips[t]));
        }
    }
    let bb: Vec<f64> = f.column_iter().map(|c| c.norm_squared()).collect();
    let column_norms: Vec<f64> = a.column_iter().map(|c| c.norm()).collect();
    // The least-squares representation from the SVD of A itself, not of the
    // normal equations AᵀA: those square A's condition number, and their
    // rounding (about 1e-7 of the field on the PUMA's touches) is no longer
    // rounding-sized once the columns are scaled. A shift along z0 is Δd1
    // exactly; solved from AᵀA it also carried 3e-7 mm of a5 and d5 that
    // changed with the last bits of the data, and d1's column, numerically
    // zero in H, scaled those into the seen basis: the prior along the
    // touches' weakest direction, and so the answer, moved with them (a 1e-9°
    // change to one joint reading moved a5 by 0.2 mm). Singular values below
    // √1e-13 of the largest are dropped, as 1e-13 of AᵀA's were.
    let svd = a.clone().svd(true, true);
    let tol = 1e-13f64.sqrt() * svd.singular_values.max();
    // How large `H v` would be for a generic motion of the same size: the ratio of
    // the constraint matrix's size to the position Jacobian's, times the size of
    // the motion's displacement field.
    let gain = sys.h.norm() / a.norm().max(f64::MIN_POSITIVE);
    let mut out = Vec::new();
    for (k, m) in Motion::ALL.iter().enumerate() {
        let Ok(mut v) = svd.solve(&f.column(k).into_owned(), tol) else { continue };
        // Drop the terms that only carry rounding (their share of the field below
        // 1e-9): a rotation about z0 is θ1 alone, and a few 1e-11 of other
        // parameters would, once columns are scaled, point the direction elsewhere
        // wherever a column of H is numerically zero.
        for i in 0..n {
            if v[i].abs() * column_norms[i] < 1e-9 * bb[k].sqrt() {
                v[i] = 0.0;
            }
        }
        let misfit = (&a * &v - f.column(k)).norm();
        if misfit > REPRESENTABLE * bb[k].sqrt() {
            continue;
        }
        let hv = &sys.h * &v;
        let dd = sys.dx.norm_squared();
        let c = if dd > 0.0 { sys.dx.dot(&hv) / dd } else { 0.0 };
        let scale = gain * bb[k].sqrt();
        let visibility = if scale > 0.0 { (&hv - &sys.dx * c).norm() / scale } else { 0.0 };
        if visibility > INVISIBLE {
            continue;
        }
        let (unit, unit_name) = m.report_unit();
        let max_tip = (0..sys.tips.len()).map(|t| (sys.tip_jacobian(t) * &v).norm() * unit).fold(0.0, f64::max);
        out.push(UnseenMotion {
            motion: *m,
            description: m.describe().to_string(),
            direction: ParamVector::new(set.clone(), v.iter().copied().collect()),
            max_tip_displacement_mm: max_tip,
            report_unit: unit_name.to_string(),
            visibility,
        });
    }
    out
}

/// An orthonormal basis (in column-scaled coordinates `x = S Δρ`) of the unseen
/// motions' directions.
pub fn scaled_basis(motions: &[UnseenMotion], scales: &DVector<f64>) -> Vec<DVector<f64>> {
    let mut basis: Vec<DVector<f64>> = Vec::new();
    for m in motions {
        let mut g = DVector::from_iterator(scales.len(), m.direction.values.iter().zip(scales.iter()).map(|(v, s)| v * s));
        for b in &basis {
            let c = b.dot(&g);
            g.axpy(-c, b, 1.0);
        }
        let nrm = g.norm();
        if nrm > 1e-9 {
            basis.push(g / nrm);
        }
    }
    basis
}

