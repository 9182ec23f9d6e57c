//! Plane-constraint error models (thesis §5.2) and the length reference.
//!
//! Every model turns the touches of a [`TouchSet`] and a current kinematic model
//! into a linear system `H Δρ + ΔX = 0` (Eq. 5.9): `ΔX` is the constraint residual
//! evaluated with the current model from the joint readings alone, and `H` is its
//! exact derivative with respect to the parameter errors, built from the position
//! rows of the special Jacobian (Eq. 5.1). Because `H` is the exact Jacobian of
//! `ΔX`, the same system serves the linear solvers of the outer iteration and the
//! Levenberg–Marquardt solver on the nonlinear problem.
//!
//! * Aligned planes, Eq. 5.10–5.12: the axis component of the difference of two
//!   consecutive touches is zero.
//! * General planes, Eq. 5.2–5.9: consecutive differences normalised by their
//!   nominal length (Eq. 5.3), the four-point determinant (Eq. 5.4) and its `detm`
//!   expansion (Eq. 5.5–5.8). The normalising lengths are frozen at the nominal
//!   model (the "≈" of Eq. 5.3), which keeps `H` the exact derivative.
//! * Per-touch plane fit (not in the thesis): each touch's distance to its plane,
//!   with the plane's offset (and for general planes its normal) as extra unknowns,
//!   eliminated by projection: the residual is the touch's distance to the best
//!   plane through its group (mean removed for aligned planes, total least squares
//!   for general ones), and `H` includes the derivative of that best plane.
//! * Length reference: the distance between the centroids of two parallel planes'
//!   touches along their normal equals the declared separation, corrected for the
//!   probe ball (see [`crate::touch::Facing`], which each declared reference
//!   carries).
//!
//! Touches are grouped by plane and the constraints never mix planes, except for a
//! declared reference.

use crate::kinematics::{Joints, ParamSet, Robot};
use crate::touch::{Axis, PlaneKind, TouchSet};
use nalgebra::{Matrix3, SymmetricEigen, Vector3};
use serde::{Deserialize, Serialize};

use super::IdentifyError;
use super::system::{ErrorModel, LinearSystem};

/// Which plane-constraint formulation to use.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum PlaneModel {
    /// The thesis's difference models, per declared plane kind: Eq. 5.10–5.12 for
    /// aligned planes, Eq. 5.2–5.9 for general ones.
    Difference,
    /// Eq. 5.2–5.9 for every plane, whatever is declared (Table 5.2's protocol).
    General,
    /// Per-touch distance to the fitted plane, per declared plane kind.
    Fit,
    /// Per-touch distance to the fitted plane, every plane of unknown orientation.
    FitGeneral,
}

impl PlaneModel {
    pub const ALL: [PlaneModel; 4] = [PlaneModel::Difference, PlaneModel::General, PlaneModel::Fit, PlaneModel::FitGeneral];

    pub fn name(self) -> &'static str {
        match self {
            PlaneModel::Difference => "difference",
            PlaneModel::General => "general",
            PlaneModel::Fit => "fit",
            PlaneModel::FitGeneral => "fit-general",
        }
    }

    fn treats_all_as_general(self) -> bool {
        matches!(self, PlaneModel::General | PlaneModel::FitGeneral)
    }

    fn is_fit(self) -> bool {
        matches!(self, PlaneModel::Fit | PlaneModel::FitGeneral)
    }
}

impl std::str::FromStr for PlaneModel {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        PlaneModel::ALL
            .into_iter()
            .find(|m| m.name() == s)
            .ok_or_else(|| format!("unknown plane model {s:?}: expected difference, general, fit or fit-general"))
    }
}

/// The plane treatment actually used for one group.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum GroupKind {
    Aligned(Axis),
    /// With the approximate normal used to orient fitted normals.
    General(Vector3<f64>),
}

/// The touches of one plane, in recorded order.
#[derive(Debug, Clone)]
pub struct PlaneGroup {
    pub name: String,
    pub kind: GroupKind,
    pub joints: Vec<Joints>,
    /// Indices of the touches in the [`TouchSet`].
    pub touch_indices: Vec<usize>,
}

/// A length-reference constraint between two groups.
#[derive(Debug, Clone)]
pub struct Reference {
    pub a: usize,
    pub b: usize,
    /// Distance between the planes of ball centres, mm.
    pub centre_separation: f64,
    /// +1 if plane b lies on the positive side of plane a along the normal used,
    /// −1 otherwise, fixed from the nominal data.
    sign: f64,
}

/// Options of the plane problem.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PlaneOptions {
    pub model: PlaneModel,
    /// Radius of the probe's ruby ball, mm (only length references use it).
    pub ball_radius_mm: f64,
}

impl Default for PlaneOptions {
    fn default() -> Self {
        PlaneOptions { model: PlaneModel::Difference, ball_radius_mm: 0.0 }
    }
}

/// Touches grouped by plane, with the chosen model: everything needed to build
/// `H` and `ΔX` for any kinematic model.
#[derive(Debug, Clone)]
pub struct PlaneProblem {
    pub groups: Vec<PlaneGroup>,
    pub references: Vec<Reference>,
    pub model: PlaneModel,
    pub set: ParamSet,
    /// Eq. 5.3's normalising lengths per group, frozen at the nominal model.
    lengths: Vec<Vec<f64>>,
    /// Median normalising length: multiplies the (dimensionless) determinant rows
    /// so they read in millimetres beside reference rows.
    det_scale: f64,
}

/// Minimum number of touches per plane a model needs to give any equation.
fn min_touches(kind: GroupKind, model: PlaneModel) -> usize {
    match (kind, model.is_fit()) {
        (GroupKind::Aligned(_), _) => 2,
        (GroupKind::General(_), false) => 4,
        (GroupKind::General(_), true) => 4,
    }
}

impl PlaneProblem {
    /// Groups the touches and checks the declarations.
    pub fn new(touches: &TouchSet, nominal: &Robot, set: &ParamSet, options: &PlaneOptions) -> Result<Self, IdentifyError> {
        if nominal.chain().columns(set).is_none() {
            return Err(IdentifyError::ParameterSet { reason: "the set names link 0 but the robot has no base link".into() });
        }
        let mut groups: Vec<PlaneGroup> = Vec::new();
        for spec in &touches.planes {
            if groups.iter().any(|g| g.name == spec.name) {
                return Err(IdentifyError::Declaration { what: format!("plane {:?} is declared twice", spec.name) });
            }
            let kind = match (spec.kind, options.model.treats_all_as_general()) {
                (PlaneKind::Aligned { axis }, false) => GroupKind::Aligned(axis),
                (PlaneKind::Aligned { axis }, true) => {
                    let mut n = Vector3::zeros();
                    n[axis.index()] = 1.0;
                    GroupKind::General(n)
                }
                (PlaneKind::General { normal }, _) => {
                    let n = Vector3::from(normal);
                    if !(n.norm() > 0.0) || !n.iter().all(|v| v.is_finite()) {
                        return Err(IdentifyError::Declaration { what: format!("plane {:?} has a zero or non-finite normal", spec.name) });
                    }
                    GroupKind::General(n.normalize())
                }
            };
            groups.push(PlaneGroup { name: spec.name.clone(), kind, joints: Vec::new(), touch_indices: Vec::new() });
        }
        for (i, t) in touches.touches.iter().enumerate() {
            let Some(g) = groups.iter_mut().find(|g| g.name == t.plane) else {
                return Err(IdentifyError::Declaration { what: format!("touch {} (index {}) is on plane {:?}, which is not declared", i, t.index, t.plane) });
            };
            if let Some(k) = t.joints_deg.iter().position(|v| !v.is_finite()) {
                return Err(IdentifyError::Declaration { what: format!("touch {} (index {}) has a non-finite joint J{}", i, t.index, k + 1) });
            }
            g.joints.push(t.joints_rad());
            g.touch_indices.push(i);
        }
        // Planes without touches carry no constraint; drop them, but a reference
        // to one is an error below.
        for g in &groups {
            let need = min_touches(g.kind, options.model);
            if !g.joints.is_empty() && g.joints.len() < need {
                return Err(IdentifyError::TooFewTouches {
                    detail: format!("plane {:?} has {} touches; the {} model needs at least {} per plane", g.name, g.joints.len(), options.model.name(), need),
                    more_needed: need - g.joints.len(),
                });
            }
        }
        let mut references = Vec::new();
        for (k, r) in touches.references.iter().enumerate() {
            let find = |name: &str| groups.iter().position(|g| g.name == name && !g.joints.is_empty());
            let (Some(a), Some(b)) = (find(&r.planes[0]), find(&r.planes[1])) else {
                return Err(IdentifyError::Declaration { what: format!("length reference {} names planes {:?} and {:?}; both must be declared and touched", k, r.planes[0], r.planes[1]) });
            };
            if a == b {
                return Err(IdentifyError::Declaration { what: format!("length reference {k} names plane {:?} twice", r.planes[0]) });
            }
            // Zero: one plate touched as two planes (in two arm
            // configurations), whose offsets the reference ties together.
            if !(r.separation_mm.is_finite() && r.separation_mm >= 0.0) {
                return Err(IdentifyError::Declaration { what: format!("length reference {k}: separation_mm must be zero or more, got {}", r.separation_mm) });
            }
            let parallel = match (groups[a].kind, groups[b].kind) {
                (GroupKind::Aligned(x), GroupKind::Aligned(y)) => x == y,
                (GroupKind::General(n), GroupKind::General(m)) => n.dot(&m).abs() > (5f64).to_radians().cos(),
                _ => false,
            };
            if !parallel {
                return Err(IdentifyError::Declaration { what: format!("length reference {k}: planes {:?} and {:?} are not declared parallel", r.planes[0], r.planes[1]) });
            }
            let centre_separation = r.facing.centre_separation(r.separation_mm, options.ball_radius_mm);
            if !(centre_separation >= 0.0) {
                return Err(IdentifyError::Declaration { what: format!("length reference {k}: the ball-centre separation {centre_separation} mm is not positive (ball radius {} mm, facing {})", options.ball_radius_mm, r.facing.name()) });
            }
            references.push(Reference { a, b, centre_separation, sign: 1.0 });
        }
        let groups: Vec<PlaneGroup> = groups;
        let mut problem = PlaneProblem { groups, references, model: options.model, set: set.clone(), lengths: Vec::new(), det_scale: 1.0 };
        // Freeze Eq. 5.3's lengths and the references' signs at the nominal model.
        let chain = nominal.chain();
        let tips: Vec<Vec<Vector3<f64>>> = problem.groups.iter().map(|g| g.joints.iter().map(|q| chain.tip(q)).collect()).collect();
        let mut all = Vec::new();
        for (g, p) in problem.groups.iter().zip(&tips) {
            let l: Vec<f64> = p.windows(2).map(|w| (w[1] - w[0]).norm()).collect();
            if let Some(pos) = l.iter().position(|&x| !(x > 1e-6)) {
                let index = |k: usize| touches.touches[g.touch_indices[k]].index;
                return Err(IdentifyError::Declaration { what: format!("plane {:?}: the touches of index {} and {} (consecutive on it) are at the same place; the {} model cannot normalise their difference (Eq. 5.3): remove the repeated touch", g.name, index(pos), index(pos + 1), options.model.name()) });
            }
            all.extend(l.iter().copied());
            problem.lengths.push(l);
        }
        if !all.is_empty() {
            all.sort_by(f64::total_cmp);
            problem.det_scale = all[all.len() / 2];
        }
        for r in 0..problem.references.len() {
            let (a, b) = (problem.references[r].a, problem.references[r].b);
            let n = match problem.groups[a].kind {
                GroupKind::Aligned(axis) => axis_vector(axis),
                GroupKind::General(n0) => PlaneEigen::of(&tips[a], n0).normal,
            };
            let d = n.dot(&(centroid(&tips[b]) - centroid(&tips[a])));
            problem.references[r].sign = if d >= 0.0 { 1.0 } else { -1.0 };
        }
        Ok(problem)
    }

    /// The number of equations the model gives.
    pub fn equations(&self) -> usize {
        let per_group: usize = self
            .groups
            .iter()
            .filter(|g| !g.joints.is_empty())
            .map(|g| {
                let n = g.joints.len();
                match (g.kind, self.model.is_fit()) {
                    (_, true) => n,
                    (GroupKind::Aligned(_), false) => n - 1,
                    (GroupKind::General(_), false) => n - 3,
                }
            })
            .sum();
        per_group + self.references.len()
    }

    /// Unknowns the fit models eliminate from their rows by projection (each
    /// plane's offset, and for a general plane its normal's two degrees of
    /// freedom): the residual's degrees of freedom are the equations less these,
    /// which the noise estimate needs. The difference models have none (their
    /// rows are differences already).
    pub fn eliminated_unknowns(&self) -> usize {
        if !self.model.is_fit() {
            return 0;
        }
        self.groups
            .iter()
            .filter(|g| !g.joints.is_empty())
            .map(|g| match g.kind {
                GroupKind::Aligned(_) => 1,
                GroupKind::General(_) => 3,
            })
            .sum()
    }

    /// Equations a model needs per extra touch, for "how many more" messages.
    pub fn equations_per_touch(&self) -> usize {
        1
    }

    /// All joint readings, group by group.
    pub fn all_joints(&self) -> Vec<Joints> {
        self.groups.iter().flat_map(|g| g.joints.iter().copied()).collect()
    }

    /// `H` and `ΔX` at the model `robot`.
    pub fn linearise(&self, robot: &Robot) -> LinearSystem {
        let mut sys = LinearSystem::default();
        self.linearise_into(robot, &mut sys);
        sys
    }

    /// `H` and `ΔX` at the model `robot`, written into `sys` (which keeps its
    /// buffers when the sizes are unchanged, as from one outer iteration to the
    /// next). The kinematics of each touch are evaluated once, on the chain
    /// prepared once for `robot`; the rows are then built from them in place.
    pub fn linearise_into(&self, robot: &Robot, sys: &mut LinearSystem) {
        let n = self.set.len();
        let chain = robot.chain();
        let columns = chain.columns(&self.set).expect("parameter set checked against the robot");
        let m = self.equations();
        let touches: usize = self.groups.iter().map(|g| g.joints.len()).sum();
        sys.reset(m, n, touches);
        for (l, q) in self.groups.iter().flat_map(|g| &g.joints).enumerate() {
            let f = chain.frames(q);
            sys.set_tip(l, f.tip(), columns.iter().map(|c| f.position_column(*c)));
        }
        let mut h = std::mem::take(&mut sys.h);
        let mut dx = std::mem::take(&mut sys.dx);
        let (tips, j) = (&sys.tips[..], Jacobians { flat: &sys.tip_jacobians, n });
        // The first touch of each group among all touches.
        let starts: Vec<usize> = self.groups.iter().scan(0, |s, g| { let here = *s; *s += g.joints.len(); Some(here) }).collect();
        let mut i = 0;
        for (gi, g) in self.groups.iter().enumerate() {
            let (s, len) = (starts[gi], g.joints.len());
            if len == 0 {
                continue;
            }
            let p = &tips[s..s + len];
            match (g.kind, self.model.is_fit()) {
                (GroupKind::Aligned(axis), false) => {
                    // Eq. 5.10–5.12.
                    let a = axis.index();
                    // Touch by touch, so that the tips' Jacobians are read in
                    // the order they are stored (column by column would sweep
                    // the whole buffer once per parameter: tens of megabytes
                    // for tens of thousands of touches).
                    for t in 1..len {
                        for c in 0..n {
                            h[(i + t - 1, c)] = column3(j, s + t, c)[a] - column3(j, s + t - 1, c)[a];
                        }
                    }
                    for t in 1..len {
                        dx[i + t - 1] = p[t][a] - p[t - 1][a];
                    }
                    i += len - 1;
                }
                (GroupKind::General(_), false) => {
                    // Eq. 5.2–5.8 with the normalisation of Eq. 5.3.
                    let lengths = &self.lengths[gi];
                    let d = |t: usize| (p[t + 1] - p[t]) / lengths[t];
                    let dj = |t: usize, c: usize| (column3(j, s + t + 1, c) - column3(j, s + t, c)) / lengths[t];
                    for t in 0..(len - 1).saturating_sub(2) {
                        let (da, db, dc) = (d(t), d(t + 1), d(t + 2));
                        // detm(ΔJ_a, Δp_b, Δp_c) = (Δp_b × Δp_c)ᵀ ΔJ_a, and cyclically.
                        let (wa, wb, wc) = (db.cross(&dc), dc.cross(&da), da.cross(&db));
                        for c in 0..n {
                            h[(i, c)] = (wa.dot(&dj(t, c)) + wb.dot(&dj(t + 1, c)) + wc.dot(&dj(t + 2, c))) * self.det_scale;
                        }
                        dx[i] = da.dot(&db.cross(&dc)) * self.det_scale;
                        i += 1;
                    }
                }
                (GroupKind::Aligned(axis), true) => {
                    let a = axis.index();
                    let mf = len as f64;
                    let mean_p = p.iter().map(|p| p[a]).sum::<f64>() / mf;
                    // Touch by touch, in storage order (see above); each mean
                    // sums its touches in the same order as before. Only the
                    // axis component of each column is read.
                    let touches = &j.flat[3 * n * s..3 * n * (s + len)];
                    let mut mean_j = vec![0.0; n];
                    for touch in touches.chunks_exact(3 * n) {
                        for (m, column) in mean_j.iter_mut().zip(touch.chunks_exact(3)) {
                            *m += column[a];
                        }
                    }
                    for m in &mut mean_j {
                        *m /= mf;
                    }
                    // A block of touches at a time (their Jacobians stay in the
                    // first-level cache), written column by column: `H` is
                    // stored by columns, so each column's rows of the block are
                    // one contiguous run rather than one scattered entry per
                    // touch.
                    const BLOCK: usize = 16;
                    let rows = h.nrows();
                    let h = h.as_mut_slice();
                    for (b, block) in touches.chunks(3 * n * BLOCK).enumerate() {
                        let first = i + b * BLOCK;
                        for (c, mean) in mean_j.iter().enumerate() {
                            let out = &mut h[c * rows + first..][..block.len() / (3 * n)];
                            for (v, touch) in out.iter_mut().zip(block.chunks_exact(3 * n)) {
                                *v = touch[3 * c + a] - mean;
                            }
                        }
                    }
                    for t in 0..len {
                        dx[i + t] = p[t][a] - mean_p;
                    }
                    i += len;
                }
                (GroupKind::General(n0), true) => {
                    // Each touch's distance to the total-least-squares plane, and
                    // its derivative through the fitted plane (see `PlaneEigen`).
                    let e = PlaneEigen::of(p, n0);
                    for c in 0..n {
                        let (dn, dc) = e.normal_column(p, j, s, c);
                        for t in 0..len {
                            let q = p[t] - e.centroid;
                            h[(i + t, c)] = q.dot(&dn) + e.normal.dot(&(column3(j, s + t, c) - dc));
                        }
                    }
                    for t in 0..len {
                        dx[i + t] = e.normal.dot(&(p[t] - e.centroid));
                    }
                    i += len;
                }
            }
        }
        for r in &self.references {
            let (sa, la, sb, lb) = (starts[r.a], self.groups[r.a].joints.len(), starts[r.b], self.groups[r.b].joints.len());
            let (pa, pb) = (&tips[sa..sa + la], &tips[sb..sb + lb]);
            let gap = centroid(pb) - centroid(pa);
            // Weighted like the touches it summarises: a centroid difference of n
            // touches a side has √(2/n) times a touch's noise.
            let w = ((la.min(lb) as f64) / 2.0).sqrt();
            let scale = r.sign * w;
            match self.groups[r.a].kind {
                GroupKind::Aligned(axis) => {
                    let a = axis.index();
                    for c in 0..n {
                        h[(i, c)] = (mean_column(j, sb, lb, c)[a] - mean_column(j, sa, la, c)[a]) * scale;
                    }
                    dx[i] = (r.sign * gap[a] - r.centre_separation) * w;
                }
                GroupKind::General(n0) => {
                    let e = PlaneEigen::of(pa, n0);
                    for c in 0..n {
                        let (dn, dca) = e.normal_column(pa, j, sa, c);
                        h[(i, c)] = (gap.dot(&dn) + e.normal.dot(&(mean_column(j, sb, lb, c) - dca))) * scale;
                    }
                    dx[i] = (r.sign * e.normal.dot(&gap) - r.centre_separation) * w;
                }
            }
            i += 1;
        }
        debug_assert_eq!(i, m, "equations() must count the rows linearise() writes");
        sys.h = h;
        sys.dx = dx;
    }
}

/// The touches' position Jacobians as [`LinearSystem::tip_jacobians`] lays
/// them out.
#[derive(Clone, Copy)]
struct Jacobians<'a> {
    flat: &'a [f64],
    n: usize,
}

/// Column `c` of touch `t`'s position Jacobian.
#[inline(always)]
fn column3(j: Jacobians<'_>, t: usize, c: usize) -> Vector3<f64> {
    let k = 3 * (j.n * t + c);
    Vector3::new(j.flat[k], j.flat[k + 1], j.flat[k + 2])
}

/// Column `c` of the mean position Jacobian of touches `start .. start + len`:
/// the derivative of their centroid.
fn mean_column(j: Jacobians<'_>, start: usize, len: usize, c: usize) -> Vector3<f64> {
    (0..len).fold(Vector3::zeros(), |acc, t| acc + column3(j, start + t, c)) / len as f64
}

pub fn axis_vector(axis: Axis) -> Vector3<f64> {
    let mut n = Vector3::zeros();
    n[axis.index()] = 1.0;
    n
}

fn centroid(p: &[Vector3<f64>]) -> Vector3<f64> {
    p.iter().sum::<Vector3<f64>>() / p.len() as f64
}

/// The total-least-squares plane through a group of touches: the eigen-
/// decomposition of their scatter matrix `S = Σ q qᵀ` (`q` the touches less
/// their centroid), eigenvalues `λ1 ≥ λ2 ≥ λ3`, the normal `e3` oriented along
/// the declared approximate normal.
struct PlaneEigen {
    centroid: Vector3<f64>,
    normal: Vector3<f64>,
    e1: Vector3<f64>,
    e2: Vector3<f64>,
    l1: f64,
    l2: f64,
    l3: f64,
}

impl PlaneEigen {
    fn of(p: &[Vector3<f64>], n0: Vector3<f64>) -> Self {
        let c = centroid(p);
        let mut s = Matrix3::zeros();
        for x in p {
            let q = x - c;
            s += q * q.transpose();
        }
        let eig = SymmetricEigen::new(s);
        let mut idx = [0usize, 1, 2];
        idx.sort_by(|&a, &b| eig.eigenvalues[b].total_cmp(&eig.eigenvalues[a]));
        let mut normal: Vector3<f64> = eig.eigenvectors.column(idx[2]).into_owned();
        if normal.dot(&n0) < 0.0 {
            normal = -normal;
        }
        PlaneEigen {
            centroid: c,
            normal,
            e1: eig.eigenvectors.column(idx[0]).into_owned(),
            e2: eig.eigenvectors.column(idx[1]).into_owned(),
            l1: eig.eigenvalues[idx[0]],
            l2: eig.eigenvalues[idx[1]],
            l3: eig.eigenvalues[idx[2]],
        }
    }

    /// Column `c` of the normal's derivative, for the touches `p` whose position
    /// Jacobians are rows `3·start ..` of `j`, and column `c` of the derivative
    /// of their centroid. First-order eigenvector perturbation of the scatter
    /// matrix: `dn = Σ_k e_k (e_kᵀ dS n)/(λ3 − λ_k)`, with
    /// `dS n = Σ_l (dq_l r_l + q_l (n·dq_l))`, `r_l = n·q_l`.
    fn normal_column(&self, p: &[Vector3<f64>], j: Jacobians<'_>, start: usize, c: usize) -> (Vector3<f64>, Vector3<f64>) {
        let dc = mean_column(j, start, p.len(), c);
        let mut w = Vector3::zeros();
        for (t, x) in p.iter().enumerate() {
            let q = x - self.centroid;
            let dq = column3(j, start + t, c) - dc;
            w += dq * self.normal.dot(&q) + q * self.normal.dot(&dq);
        }
        let dn = self.e1 * self.e1.dot(&w) / (self.l3 - self.l1) + self.e2 * self.e2.dot(&w) / (self.l3 - self.l2);
        (dn, dc)
    }
}

/// Splits each plane's touches: the last `fraction` of them (rounded down) are
/// held out for testing, the rest calibrate.
pub fn split_holdout(touches: &TouchSet, fraction: f64) -> (TouchSet, TouchSet) {
    let mut cal = touches.with_touches(Vec::new());
    let mut test = cal.clone();
    for spec in &touches.planes {
        let on: Vec<_> = touches.on_plane(&spec.name).collect();
        let held = ((on.len() as f64) * fraction.clamp(0.0, 0.9)).floor() as usize;
        let (a, b) = on.split_at(on.len() - held);
        cal.touches.extend(a.iter().map(|&t| t.clone()));
        test.touches.extend(b.iter().map(|&t| t.clone()));
    }
    (cal, test)
}

/// Deviations of held-out touches from each plane as the calibration touches
/// place it under `robot` (Table 5.7 without external truth): the plane's offset
/// (aligned) or offset and normal (general, or all planes for the general
/// models) are fitted to the calibration touches, then each test touch's signed
/// distance is taken.
pub fn holdout_deviations(robot: &Robot, calibration: &TouchSet, test: &TouchSet, model: PlaneModel) -> Vec<(String, Vec<f64>)> {
    plane_deviations(robot, calibration, test, model).into_iter().filter(|p| !p.test.is_empty()).map(|p| (p.plane, p.test)).collect()
}

/// One plane's touches under one model, placed by its calibration touches
/// ([`plane_deviations`]).
pub struct PlaneDeviations {
    pub plane: String,
    /// The ball centres, the plane's calibration touches first, then its test
    /// touches, each in recorded order.
    pub tips: Vec<Vector3<f64>>,
    /// The signed distances of the calibration touches and of the test touches
    /// from the plane the calibration touches place, mm.
    pub calibration: Vec<f64>,
    pub test: Vec<f64>,
}

/// [`holdout_deviations`] with the calibration touches' own deviations and
/// every ball centre, for each plane with three calibration touches or more
/// (held-out touches or not): the held-out check and the figures of every
/// touch read one evaluation of each touch's kinematics instead of one each.
pub fn plane_deviations(robot: &Robot, calibration: &TouchSet, test: &TouchSet, model: PlaneModel) -> Vec<PlaneDeviations> {
    let chain = robot.chain();
    let pos = |ts: &TouchSet, name: &str| -> Vec<Vector3<f64>> { ts.on_plane(name).map(|t| chain.tip(&t.joints_rad())).collect() };
    let mut out = Vec::new();
    for spec in &calibration.planes {
        let cal = pos(calibration, &spec.name);
        if cal.len() < 3 {
            continue;
        }
        let tst = pos(test, &spec.name);
        let c = centroid(&cal);
        let n = match (spec.kind, model.treats_all_as_general()) {
            (PlaneKind::Aligned { axis }, false) => axis_vector(axis),
            (kind, _) => {
                let n0 = match kind {
                    PlaneKind::Aligned { axis } => axis_vector(axis),
                    PlaneKind::General { normal } => Vector3::from(normal),
                };
                PlaneEigen::of(&cal, n0).normal
            }
        };
        let deviation = |p: &Vector3<f64>| n.dot(&(p - c));
        let (calibration, test) = (cal.iter().map(deviation).collect(), tst.iter().map(deviation).collect());
        let mut tips = cal;
        tips.extend(tst);
        out.push(PlaneDeviations { plane: spec.name.clone(), tips, calibration, test });
    }
    out
}

impl ErrorModel for PlaneProblem {
    fn parameters(&self) -> &ParamSet {
        &self.set
    }
    fn linearise(&self, robot: &Robot) -> LinearSystem {
        PlaneProblem::linearise(self, robot)
    }
    fn linearise_into(&self, robot: &Robot, sys: &mut LinearSystem) {
        PlaneProblem::linearise_into(self, robot, sys)
    }
    fn name(&self) -> String {
        self.model.name().to_string()
    }
    fn eliminated_unknowns(&self) -> usize {
        PlaneProblem::eliminated_unknowns(self)
    }
}
