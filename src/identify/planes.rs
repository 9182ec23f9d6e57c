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
//!   probe ball (see [`Facing`]).
//!
//! Touches are grouped by plane and the constraints never mix planes, except for a
//! declared reference.

use crate::kinematics::{Joints, ParamSet, Robot};
use crate::touch::{Axis, PlaneKind, TouchSet};
use nalgebra::{DMatrix, DVector, Matrix3, Matrix3xX, RowDVector, SymmetricEigen, Vector3};
use serde::{Deserialize, Serialize};

use super::IdentifyError;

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

/// How the two faces of a length reference face the probe. The recorded location
/// is the probe ball's centre, so a face's touches lie on a plane offset from the
/// face by the ball radius `r`, towards the side the probe came from. The distance
/// between the two planes of ball centres is therefore the declared face
/// separation plus `2r` for the two outer faces of a gauge block, plus 0 for two
/// faces of a step plate that face the same way, and minus `2r` for the two inner
/// faces of a slot.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Facing {
    /// Outer faces of a gauge block, probed from outside: centres `D + 2r` apart.
    #[default]
    Outward,
    /// Faces that look the same way (a step): centres `D` apart.
    SameWay,
    /// Faces that look at each other (a slot): centres `D − 2r` apart.
    Inward,
}

impl Facing {
    /// The distance between the planes of ball centres.
    pub fn centre_separation(self, face_separation_mm: f64, ball_radius_mm: f64) -> f64 {
        match self {
            Facing::Outward => face_separation_mm + 2.0 * ball_radius_mm,
            Facing::SameWay => face_separation_mm,
            Facing::Inward => face_separation_mm - 2.0 * ball_radius_mm,
        }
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
    /// Facing of each declared length reference, in declaration order; missing
    /// entries are [`Facing::Outward`].
    pub facings: Vec<Facing>,
}

impl Default for PlaneOptions {
    fn default() -> Self {
        PlaneOptions { model: PlaneModel::Difference, ball_radius_mm: 0.0, facings: Vec::new() }
    }
}

/// The linear identification system `H Δρ + ΔX = 0`.
#[derive(Debug, Clone)]
pub struct LinearSystem {
    pub h: DMatrix<f64>,
    pub dx: DVector<f64>,
    /// The tip position at each observation and the position rows of its special
    /// Jacobian, as the linearisation computed them (reused by the unseen-motion
    /// analysis).
    pub tips: Vec<(Vector3<f64>, Matrix3xX<f64>)>,
}

impl LinearSystem {
    pub fn rms(&self) -> f64 {
        if self.dx.is_empty() { 0.0 } else { self.dx.norm() / (self.dx.len() as f64).sqrt() }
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

/// A touch's position and the position rows of its special Jacobian.
struct Kin {
    p: Vec<Vector3<f64>>,
    j: Vec<Matrix3xX<f64>>,
}

fn kin(robot: &Robot, set: &ParamSet, joints: &[Joints]) -> Kin {
    let mut p = Vec::with_capacity(joints.len());
    let mut j = Vec::with_capacity(joints.len());
    for q in joints {
        p.push(robot.fk(q).translation.vector);
        let sj = robot.special_jacobian(q, set).expect("parameter set checked against the robot");
        j.push(sj.fixed_rows::<3>(0).into_owned());
    }
    Kin { p, j }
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
        if nominal.special_jacobian(&[0.0; 6], set).is_none() {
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
            if !(r.separation_mm.is_finite() && r.separation_mm > 0.0) {
                return Err(IdentifyError::Declaration { what: format!("length reference {k}: separation_mm must be positive, got {}", r.separation_mm) });
            }
            let parallel = match (groups[a].kind, groups[b].kind) {
                (GroupKind::Aligned(x), GroupKind::Aligned(y)) => x == y,
                (GroupKind::General(n), GroupKind::General(m)) => n.dot(&m).abs() > (5f64).to_radians().cos(),
                _ => false,
            };
            if !parallel {
                return Err(IdentifyError::Declaration { what: format!("length reference {k}: planes {:?} and {:?} are not declared parallel", r.planes[0], r.planes[1]) });
            }
            let facing = options.facings.get(k).copied().unwrap_or_default();
            let centre_separation = facing.centre_separation(r.separation_mm, options.ball_radius_mm);
            if !(centre_separation > 0.0) {
                return Err(IdentifyError::Declaration { what: format!("length reference {k}: the ball-centre separation {centre_separation} mm is not positive (ball radius {} mm, {facing:?})", options.ball_radius_mm) });
            }
            references.push(Reference { a, b, centre_separation, sign: 1.0 });
        }
        let groups: Vec<PlaneGroup> = groups;
        let mut problem = PlaneProblem { groups, references, model: options.model, set: set.clone(), lengths: Vec::new(), det_scale: 1.0 };
        // Freeze Eq. 5.3's lengths and the references' signs at the nominal model.
        let kins: Vec<Kin> = problem.groups.iter().map(|g| kin(nominal, set, &g.joints)).collect();
        let mut all = Vec::new();
        for (g, k) in problem.groups.iter().zip(&kins) {
            let l: Vec<f64> = k.p.windows(2).map(|w| (w[1] - w[0]).norm()).collect();
            if let Some(pos) = l.iter().position(|&x| !(x > 1e-6)) {
                return Err(IdentifyError::Declaration { what: format!("plane {:?}: touches {} and {} are at the same place; the difference model cannot normalise them (Eq. 5.3)", g.name, g.touch_indices[pos], g.touch_indices[pos + 1]) });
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
            let n = problem.reference_normal(a, &kins[a]);
            let d = n.dot(&(centroid(&kins[b].p) - centroid(&kins[a].p)));
            problem.references[r].sign = if d >= 0.0 { 1.0 } else { -1.0 };
        }
        Ok(problem)
    }

    fn reference_normal(&self, a: usize, k: &Kin) -> Vector3<f64> {
        match self.groups[a].kind {
            GroupKind::Aligned(axis) => axis_vector(axis),
            GroupKind::General(n0) => fit_plane(&k.p, &k.j, n0).normal,
        }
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
        let n = self.set.len();
        let kins: Vec<Kin> = self.groups.iter().map(|g| kin(robot, &self.set, &g.joints)).collect();
        // Rows are written straight into H and ΔX.
        let m = self.equations();
        let mut h = DMatrix::zeros(m, n);
        let mut dx = DVector::zeros(m);
        let mut i = 0;
        let mut push = |row: &RowDVector<f64>, v: f64| {
            h.set_row(i, row);
            dx[i] = v;
            i += 1;
        };
        for (gi, (g, k)) in self.groups.iter().zip(&kins).enumerate() {
            if g.joints.is_empty() {
                continue;
            }
            match (g.kind, self.model.is_fit()) {
                (GroupKind::Aligned(axis), false) => {
                    // Eq. 5.10–5.12.
                    let a = axis.index();
                    for l in 1..k.p.len() {
                        let h = k.j[l].row(a) - k.j[l - 1].row(a);
                        push(&h, k.p[l][a] - k.p[l - 1][a]);
                    }
                }
                (GroupKind::General(_), false) => {
                    // Eq. 5.2–5.8 with the normalisation of Eq. 5.3.
                    let len = &self.lengths[gi];
                    let d: Vec<Vector3<f64>> = (1..k.p.len()).map(|l| (k.p[l] - k.p[l - 1]) / len[l - 1]).collect();
                    let dj: Vec<Matrix3xX<f64>> = (1..k.p.len()).map(|l| (&k.j[l] - &k.j[l - 1]) / len[l - 1]).collect();
                    for t in 0..d.len().saturating_sub(2) {
                        let (da, db, dc) = (d[t], d[t + 1], d[t + 2]);
                        // detm(ΔJ_a, Δp_b, Δp_c) = (Δp_b × Δp_c)ᵀ ΔJ_a, and cyclically.
                        let h = (db.cross(&dc)).transpose() * &dj[t] + (dc.cross(&da)).transpose() * &dj[t + 1] + (da.cross(&db)).transpose() * &dj[t + 2];
                        let det = da.dot(&db.cross(&dc));
                        push(&(h * self.det_scale), det * self.det_scale);
                    }
                }
                (GroupKind::Aligned(axis), true) => {
                    let a = axis.index();
                    let m = k.p.len() as f64;
                    let mean_p = k.p.iter().map(|p| p[a]).sum::<f64>() / m;
                    let mut mean_j = RowDVector::zeros(n);
                    for j in &k.j {
                        mean_j += j.row(a);
                    }
                    mean_j /= m;
                    for l in 0..k.p.len() {
                        push(&(k.j[l].row(a) - &mean_j), k.p[l][a] - mean_p);
                    }
                }
                (GroupKind::General(n0), true) => {
                    let fit = fit_plane(&k.p, &k.j, n0);
                    for l in 0..k.p.len() {
                        push(&fit.residual_jacobian.row(l).into_owned(), fit.residuals[l]);
                    }
                }
            }
        }
        for r in &self.references {
            let (ka, kb) = (&kins[r.a], &kins[r.b]);
            let (ca, cb) = (centroid(&ka.p), centroid(&kb.p));
            let (dca, dcb) = (mean_jacobian(&ka.j), mean_jacobian(&kb.j));
            let gap = cb - ca;
            let (value, h) = match self.groups[r.a].kind {
                GroupKind::Aligned(axis) => {
                    let a = axis.index();
                    (gap[a], (dcb.row(a) - dca.row(a)).into_owned())
                }
                GroupKind::General(n0) => {
                    let fit = fit_plane(&ka.p, &ka.j, n0);
                    (fit.normal.dot(&gap), gap.transpose() * &fit.normal_jacobian + fit.normal.transpose() * (&dcb - &dca))
                }
            };
            // Weighted like the touches it summarises: a centroid difference of n
            // touches a side has √(2/n) times a touch's noise.
            let w = ((ka.p.len().min(kb.p.len()) as f64) / 2.0).sqrt();
            push(&(h * (r.sign * w)), (r.sign * value - r.centre_separation) * w);
        }
        debug_assert_eq!(i, m, "equations() must count the rows linearise() writes");
        let tips = kins.into_iter().flat_map(|k| k.p.into_iter().zip(k.j)).collect();
        LinearSystem { h, dx, tips }
    }
}

pub fn axis_vector(axis: Axis) -> Vector3<f64> {
    let mut n = Vector3::zeros();
    n[axis.index()] = 1.0;
    n
}

fn centroid(p: &[Vector3<f64>]) -> Vector3<f64> {
    p.iter().sum::<Vector3<f64>>() / p.len() as f64
}

fn mean_jacobian(j: &[Matrix3xX<f64>]) -> Matrix3xX<f64> {
    let mut m = Matrix3xX::zeros(j[0].ncols());
    for x in j {
        m += x;
    }
    m / j.len() as f64
}

/// The total-least-squares plane through a group of touches and its derivatives.
pub struct PlaneFit {
    pub centroid: Vector3<f64>,
    pub normal: Vector3<f64>,
    /// Signed distance of each touch from the plane.
    pub residuals: Vec<f64>,
    /// d(normal)/dΔρ, 3 × n.
    pub normal_jacobian: Matrix3xX<f64>,
    /// d(residual_l)/dΔρ, one row per touch.
    pub residual_jacobian: DMatrix<f64>,
}

/// Fits a plane to points `p` whose derivatives are `j` (3 × n each), orienting
/// the normal along `n0`. The derivative of the normal is first-order eigenvector
/// perturbation of the scatter matrix: `dn = Σ_k e_k (e_kᵀ dS n)/(λ_n − λ_k)`.
pub fn fit_plane(p: &[Vector3<f64>], j: &[Matrix3xX<f64>], n0: Vector3<f64>) -> PlaneFit {
    let c = centroid(p);
    let q: Vec<Vector3<f64>> = p.iter().map(|x| x - c).collect();
    let mut s = Matrix3::zeros();
    for x in &q {
        s += x * x.transpose();
    }
    let eig = SymmetricEigen::new(s);
    let mut idx = [0usize, 1, 2];
    idx.sort_by(|&a, &b| eig.eigenvalues[b].total_cmp(&eig.eigenvalues[a]));
    let (l1, l2, l3) = (eig.eigenvalues[idx[0]], eig.eigenvalues[idx[1]], eig.eigenvalues[idx[2]]);
    let e1: Vector3<f64> = eig.eigenvectors.column(idx[0]).into_owned();
    let e2: Vector3<f64> = eig.eigenvectors.column(idx[1]).into_owned();
    let mut nrm: Vector3<f64> = eig.eigenvectors.column(idx[2]).into_owned();
    if nrm.dot(&n0) < 0.0 {
        nrm = -nrm;
    }
    let residuals: Vec<f64> = q.iter().map(|x| nrm.dot(x)).collect();
    let ncols = j[0].ncols();
    let dc = mean_jacobian(j);
    let dq: Vec<Matrix3xX<f64>> = j.iter().map(|x| x - &dc).collect();
    // w = dS·n = Σ_l (dq_l r_l + q_l (n·dq_l)).
    let mut w = Matrix3xX::zeros(ncols);
    for l in 0..q.len() {
        w += &dq[l] * residuals[l] + q[l] * (nrm.transpose() * &dq[l]);
    }
    let normal_jacobian = e1 * (e1.transpose() * &w) / (l3 - l1) + e2 * (e2.transpose() * &w) / (l3 - l2);
    let mut residual_jacobian = DMatrix::zeros(q.len(), ncols);
    for l in 0..q.len() {
        let row = q[l].transpose() * &normal_jacobian + nrm.transpose() * &dq[l];
        residual_jacobian.set_row(l, &row);
    }
    PlaneFit { centroid: c, normal: nrm, residuals, normal_jacobian, residual_jacobian }
}

/// Splits each plane's touches: the last `fraction` of them (rounded down) are
/// held out for testing, the rest calibrate.
pub fn split_holdout(touches: &TouchSet, fraction: f64) -> (TouchSet, TouchSet) {
    let mut cal = TouchSet { planes: touches.planes.clone(), references: touches.references.clone(), touches: Vec::new() };
    let mut test = cal.clone();
    for spec in &touches.planes {
        let on: Vec<_> = touches.on_plane(&spec.name).cloned().collect();
        let held = ((on.len() as f64) * fraction.clamp(0.0, 0.9)).floor() as usize;
        let (a, b) = on.split_at(on.len() - held);
        cal.touches.extend_from_slice(a);
        test.touches.extend_from_slice(b);
    }
    (cal, test)
}

/// Deviations of held-out touches from each plane as the calibration touches
/// place it under `robot` (Table 5.7 without external truth): the plane's offset
/// (aligned) or offset and normal (general, or all planes for the general
/// models) are fitted to the calibration touches, then each test touch's signed
/// distance is taken.
pub fn holdout_deviations(robot: &Robot, calibration: &TouchSet, test: &TouchSet, model: PlaneModel) -> Vec<(String, Vec<f64>)> {
    let pos = |ts: &TouchSet, name: &str| -> Vec<Vector3<f64>> { ts.on_plane(name).map(|t| robot.fk(&t.joints_rad()).translation.vector).collect() };
    let mut out = Vec::new();
    for spec in &calibration.planes {
        let cal = pos(calibration, &spec.name);
        let tst = pos(test, &spec.name);
        if cal.len() < 3 || tst.is_empty() {
            continue;
        }
        let c = centroid(&cal);
        let n = match (spec.kind, model.treats_all_as_general()) {
            (PlaneKind::Aligned { axis }, false) => axis_vector(axis),
            (kind, _) => {
                let n0 = match kind {
                    PlaneKind::Aligned { axis } => axis_vector(axis),
                    PlaneKind::General { normal } => Vector3::from(normal),
                };
                let j: Vec<Matrix3xX<f64>> = cal.iter().map(|_| Matrix3xX::zeros(1)).collect();
                fit_plane(&cal, &j, n0).normal
            }
        };
        out.push((spec.name.clone(), tst.iter().map(|p| n.dot(&(p - c))).collect()));
    }
    out
}
