//! The prior and the MAP system every solver shares (thesis Eq. 5.13: the α of
//! the Hopfield network's energy is here `αᵢ = σ²/σ_pᵢ²`, a ridge with a
//! meaning): the physical prior on each kinematic error, the noise variance by
//! empirical Bayes, the MAP step of one linearisation (normal equations, and
//! the SVD of the augmented system), the truncated-SVD comparator and the
//! posterior covariance `(HᵀH/σ² + Λ)⁻¹` the prediction
//! ([`predict`](super::predict)) propagates. The outer iteration that uses
//! them is [`solve`](super::solve).

use super::rnn;
use super::system::Scaled;
use crate::kinematics::{ParamId, ParamSet};
use nalgebra::{DMatrix, DVector, SymmetricEigen};
use serde::{Deserialize, Serialize};
use super::system::LinearSystem;
use std::cell::RefCell;


/// The physical prior on each kinematic error: zero mean, this standard
/// deviation by the parameter's kind. The defaults, 1 mm and 0.01 rad (0.57°),
/// are the size of the errors a PUMA 560 has after manufacture and re-assembly
/// (thesis Table 5.6's identified errors are all within ±2σ of them).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Prior {
    pub length_mm: f64,
    pub angle_rad: f64,
}

impl Default for Prior {
    fn default() -> Self {
        Prior { length_mm: 1.0, angle_rad: 0.01 }
    }
}

impl Prior {
    /// The prior standard deviation of `id` (mm or rad).
    pub fn sigma(&self, id: ParamId) -> f64 {
        if id.is_length() { self.length_mm } else { self.angle_rad }
    }

    /// The prior standard deviation of each parameter of `set`, in its order.
    pub fn widths(&self, set: &ParamSet) -> Vec<f64> {
        set.iter().map(|id| self.sigma(id)).collect()
    }
}

/// How the estimate keeps out of the directions the data cannot carry (with a
/// prior).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Estimator {
    /// MAP under the prior, the noise by empirical Bayes (the recommended rule).
    #[default]
    Map,
    /// Truncated SVD: a singular direction is estimated only where the data's
    /// precision along it exceeds the prior's (`s_k² > σ² v_kᵀ Λ v_k`), else left
    /// at nominal. The comparator of the MAP rule; it uses the SVD step whatever
    /// the solver.
    TruncatedSvd,
}

impl Estimator {
    pub fn name(self) -> &'static str {
        match self {
            Estimator::Map => "map",
            Estimator::TruncatedSvd => "truncated-svd",
        }
    }
}

impl std::str::FromStr for Estimator {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        [Estimator::Map, Estimator::TruncatedSvd].into_iter().find(|e| e.name() == s).ok_or_else(|| format!("unknown estimator {s:?}: expected map or truncated-svd"))
    }
}

/// Where the prior's widths come from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum PriorWidths {
    /// The [`Prior`] as given: one width for every length, one for every angle.
    Given,
    /// One width for the lengths and one for the angles, each estimated from
    /// the data with the noise σ by type-II maximum likelihood (evidence
    /// maximisation, EM), starting from the given prior (the recommended rule:
    /// on the ten seeds of the default simulated run, tests/data/run-sim-seeds,
    /// it takes the true near-plate error from 0.34/0.44 mm median/worst under
    /// the given prior to 0.25/0.35; `OUT=DIR scripts/calibration-seeds.sh`
    /// on copies of those logs, with and without
    /// `PROBECAL_ARGS='--prior-widths given'`).
    #[default]
    Evidence,
    /// One width per parameter by type-II maximum likelihood (automatic
    /// relevance determination), starting from the given prior.
    Ard,
}

impl PriorWidths {
    pub fn name(self) -> &'static str {
        match self {
            PriorWidths::Given => "given",
            PriorWidths::Evidence => "evidence",
            PriorWidths::Ard => "ard",
        }
    }
}

impl std::str::FromStr for PriorWidths {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        [PriorWidths::Given, PriorWidths::Evidence, PriorWidths::Ard].into_iter().find(|e| e.name() == s).ok_or_else(|| format!("unknown prior widths {s:?}: expected given, evidence or ard"))
    }
}

pub(super) fn default_prior() -> Option<Prior> {
    Some(Prior::default())
}


/// A parameter the data left (near) its prior: its posterior σ is above
/// [`LEFT_AT_PRIOR`] of the prior's, so the estimate keeps it close to nominal.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LeftAtPrior {
    pub param: ParamId,
    /// Posterior and prior standard deviations, mm or rad.
    pub posterior_sigma: f64,
    pub prior_sigma: f64,
    /// The largest tip displacement over the touches its posterior σ would
    /// cause, mm: what leaving it near nominal may cost in position.
    pub tip_effect_mm: f64,
}

/// Posterior σ over prior σ above which a parameter counts as left at its
/// prior: the data have then reduced its uncertainty by less than about 30 %.
pub const LEFT_AT_PRIOR: f64 = 0.7;

/// The MAP problem of one linearisation, restricted to the directions the data
/// can see (the complement of the unseen motions), in column-scaled
/// coordinates: minimise `‖H_r z + ΔX‖² + σ² (x₀ + W z)ᵀ Λ (x₀ + W z)` over the
/// step `z`, where `W` spans the seen directions, `x₀` is the total error so far
/// and `Λ` the prior's precision per scaled coordinate.
pub(super) struct MapSystem {
    /// Orthonormal basis of the seen directions, n × r.
    pub(super) w: DMatrix<f64>,
    pub(super) hr: DMatrix<f64>,
    /// `H_rᵀ H_r` and `H_rᵀ ΔX`.
    pub(super) g: DMatrix<f64>,
    b: DVector<f64>,
    /// Prior precision per scaled coordinate, `1/(sᵢ σ_pᵢ)²`.
    pub(super) precision: DVector<f64>,
    /// `Wᵀ Λ W` and `Wᵀ Λ x₀`.
    pub(super) pr: DMatrix<f64>,
    pub(super) c: DVector<f64>,
    /// `Λ W`, kept for `set_widths`.
    weighted: DMatrix<f64>,
    /// Degrees of freedom of the rows (equations less eliminated unknowns).
    rows_dof: f64,
    /// `ΔX` in the rows of `hr` (the linearisation's compact rows: at most `r + 1` of them,
    /// `‖H_r z + ΔX‖` unchanged), so a trial step's residual costs `r²`, not
    /// a pass over the touches.
    pub(super) dx: DVector<f64>,
    /// Without compact rows and with more rows than columns, the triangular
    /// factor `R` of `[H_r ΔX] = Q R`: `‖H_r z + ΔX‖ = ‖R [z; 1]‖`.
    residual_factor: Option<DMatrix<f64>>,
    /// The buffers of [`solve`](Self::solve).
    work: RefCell<SolveBuffers>,
}

/// What [`MapSystem::solve`] reuses from one call to the next: the matrix `A`
/// it factors in place (taken out while the factor holds it) and `L⁻¹`.
#[derive(Default)]
struct SolveBuffers {
    system: Option<DMatrix<f64>>,
    inverse: DMatrix<f64>,
}

/// An orthonormal basis of the complement of the unseen motions (scaled).
pub(super) fn seen_basis(sc: &Scaled) -> DMatrix<f64> {
    let n = sc.s.len();
    if sc.gauge.is_empty() {
        return DMatrix::identity(n, n);
    }
    let mut p = DMatrix::identity(n, n);
    for g in &sc.gauge {
        p -= g * g.transpose();
    }
    let eig = SymmetricEigen::new(p);
    let keep: Vec<usize> = (0..n).filter(|&k| eig.eigenvalues[k] > 0.5).collect();
    DMatrix::from_fn(n, keep.len(), |i, j| eig.eigenvectors[(i, keep[j])])
}

impl MapSystem {
    /// The system at one linearisation for prior standard deviations `widths`
    /// (physical, the set's order) and the total error so far `total`.
    pub(super) fn new(sys: &LinearSystem, sc: &Scaled, widths: &[f64], total: &DVector<f64>, eliminated: usize) -> MapSystem {
        let w = seen_basis(sc);
        // The linearisation's compact rows: H_r = Q R_H W and ‖H_r z + ΔX‖ =
        // ‖R_H W z + r_ΔX‖ (the rows beyond R's carry nothing).
        let hr = &sc.rows * &w;
        let g = rnn::gram(&hr);
        let b = hr.tr_mul(&sc.rows_dx);
        let rows_dof = sys.dx.len().saturating_sub(eliminated) as f64;
        let r = w.ncols();
        let m = hr.nrows();
        let residual_factor = (!sc.compact && m > r + 1).then(|| {
            let mut a = DMatrix::zeros(m, r + 1);
            a.columns_mut(0, r).copy_from(&hr);
            a.set_column(r, &sc.rows_dx);
            a.qr().r()
        });
        let mut ms = MapSystem { w, hr, g, b, precision: DVector::zeros(widths.len()), pr: DMatrix::zeros(r, r), c: DVector::zeros(r), weighted: DMatrix::zeros(0, 0), rows_dof, dx: sc.rows_dx.clone(), residual_factor, work: RefCell::default() };
        ms.set_widths(sc, widths, total);
        ms
    }

    /// Sets the prior's widths (physical, the set's order) and the total error
    /// so far: only the prior's terms change, the data's are kept.
    pub(super) fn set_widths(&mut self, sc: &Scaled, widths: &[f64], total: &DVector<f64>) {
        self.precision = DVector::from_iterator(widths.len(), widths.iter().zip(sc.s.iter()).map(|(w, s)| 1.0 / (s * w).powi(2)));
        // `Λ W` into the buffer kept for it, then `Wᵀ Λ W` and `Wᵀ Λ x₀` into
        // their own: the products `tr_mul` forms, without allocating them at
        // every width the evidence loop tries.
        let (n, r) = self.w.shape();
        if self.weighted.shape() != (n, r) {
            self.weighted = DMatrix::zeros(n, r);
        }
        for (dst, src) in self.weighted.as_mut_slice().chunks_exact_mut(n.max(1)).zip(self.w.as_slice().chunks_exact(n.max(1))) {
            for ((d, w), p) in dst.iter_mut().zip(src).zip(self.precision.iter()) {
                *d = w * p;
            }
        }
        if self.pr.shape() != (r, r) {
            self.pr = DMatrix::zeros(r, r);
        }
        self.w.tr_mul_to(&self.weighted, &mut self.pr);
        let x0 = total.component_mul(&sc.s);
        if self.c.len() != r {
            self.c = DVector::zeros(r);
        }
        self.weighted.tr_mul_to(&x0, &mut self.c);
    }

    pub(super) fn dim(&self) -> usize {
        self.w.ncols()
    }

    /// The step, the residual sum of squares it leaves and the effective
    /// degrees of freedom `tr(A⁻¹ HᵀH)` (the hat matrix's trace), for the noise
    /// variance `sigma2`.
    pub(super) fn solve(&self, sigma2: f64) -> (DVector<f64>, f64, f64) {
        let r = self.dim();
        // A floor far below any prior weight keeps A invertible when σ² is
        // rounding (noise-free data on a rank-deficient set).
        let floor = 1e-14 * (self.g.trace() / r.max(1) as f64).max(f64::MIN_POSITIVE);
        let rhs = -(&self.b + &self.c * sigma2);
        // tr(A⁻¹ G) from the factor A = L Lᵀ: with Y = L⁻¹ it is tr(Y G Yᵀ),
        // a third of the products of forming A⁻¹ and then A⁻¹ G. A and Y live
        // in buffers kept across the calls of one system (the empirical-Bayes
        // fixed point and the evidence loop solve it tens of times); A is
        // formed again for the LU only when it is not positive definite.
        let mut work = self.work.borrow_mut();
        let mut a = work.system.take().filter(|a| a.nrows() == r).unwrap_or_else(|| DMatrix::zeros(r, r));
        self.form_system(&mut a, sigma2, floor);
        let (z, dof) = match a.cholesky() {
            Some(ch) => {
                let work = &mut *work;
                lower_inverse_into(ch.l_dirty(), &mut work.inverse);
                let dof = trace_congruence(&work.inverse, &self.g);
                let z = ch.solve(&rhs);
                work.system = Some(ch.unpack_dirty());
                (z, dof)
            }
            None => {
                let mut a = DMatrix::zeros(r, r);
                self.form_system(&mut a, sigma2, floor);
                let lu = a.lu();
                let inv = lu.try_inverse().unwrap_or_else(|| DMatrix::zeros(r, r));
                (lu.solve(&rhs).unwrap_or_else(|| DVector::zeros(r)), (&inv * &self.g).trace())
            }
        };
        drop(work);
        let rss = self.residual_sum_of_squares(&z);
        (z, rss, dof)
    }

    /// `A = G + σ² Wᵀ Λ W + floor·I` into `a` (r × r), entry by entry as the
    /// matrix sum `G + Pr σ² + I floor` rounds it.
    fn form_system(&self, a: &mut DMatrix<f64>, sigma2: f64, floor: f64) {
        let r = self.dim();
        for (k, (out, (g, p))) in a.as_mut_slice().iter_mut().zip(self.g.as_slice().iter().zip(self.pr.as_slice())).enumerate() {
            // Column-major: the diagonal is every (r + 1)-th entry; elsewhere
            // the identity's zero is added as the sum adds it.
            *out = g + p * sigma2 + if k % (r + 1) == 0 { floor } else { 0.0 };
        }
    }

    /// `‖H_r z + ΔX‖²`: in the compact rows, or from the residual factor.
    fn residual_sum_of_squares(&self, z: &DVector<f64>) -> f64 {
        match &self.residual_factor {
            Some(rf) => {
                let r = z.len();
                (0..=r).map(|i| {
                    let v: f64 = (i..r).map(|j| rf[(i, j)] * z[j]).sum::<f64>() + rf[(i, r)];
                    v * v
                }).sum()
            }
            None => (&self.hr * z + &self.dx).norm_squared(),
        }
    }

    /// The noise variance by empirical Bayes, `σ² = RSS / (m − tr hat)`, iterated
    /// to its fixed point from `start` (or from the least-squares estimate),
    /// with the step at it.
    pub(super) fn empirical_bayes(&self, start: Option<f64>) -> (DVector<f64>, f64, f64) {
        let mut s2 = match start {
            Some(v) if v > 0.0 => v,
            _ => {
                let (_, rss, dof) = self.solve(0.0);
                rss / (self.rows_dof - dof).max(1.0)
            }
        };
        let mut out = self.solve(s2);
        for _ in 0..100 {
            let next = out.1 / (self.rows_dof - out.2).max(1.0);
            let done = (next - s2).abs() <= 1e-6 * s2.max(f64::MIN_POSITIVE);
            s2 = next.max(f64::MIN_POSITIVE);
            out = self.solve(s2);
            if done {
                break;
            }
        }
        (out.0, s2, out.2)
    }

    /// The posterior covariance `P = (HᵀH/σ² + Λ)⁻¹` of the errors in physical
    /// units (mm, rad, in the set's order), from the scaled system `sc` at the
    /// answer and the noise variance `sigma2`: the unseen motions, projected out
    /// of `H`, keep the prior's variance.
    pub(super) fn posterior_covariance(&self, sc: &Scaled, sigma2: f64) -> DMatrix<f64> {
        self.posterior_covariance_with(&rnn::gram(&sc.rows), sc, sigma2)
    }

    /// [`posterior_covariance`](Self::posterior_covariance) with `HᵀH` of the
    /// scaled, projected system given (`gram`).
    pub(super) fn posterior_covariance_with(&self, gram: &DMatrix<f64>, sc: &Scaled, sigma2: f64) -> DMatrix<f64> {
        let n = sc.s.len();
        let a = self.posterior_precision(gram, sigma2);
        let inv = a.clone().cholesky().map(|c| c.inverse()).or_else(|| a.try_inverse()).unwrap_or_else(|| DMatrix::zeros(n, n));
        DMatrix::from_fn(n, n, |i, j| inv[(i, j)] / (sc.s[i] * sc.s[j]))
    }

    /// `HᵀH/σ² + Λ` in scaled coordinates.
    fn posterior_precision(&self, gram: &DMatrix<f64>, sigma2: f64) -> DMatrix<f64> {
        let mut a = gram / sigma2.max(f64::MIN_POSITIVE);
        for i in 0..a.nrows() {
            a[(i, i)] += self.precision[i];
        }
        a
    }

    /// The diagonal of [`posterior_covariance_with`](Self::posterior_covariance_with)
    /// (the variances, physical units), without forming the rest: with
    /// `A = L Lᵀ`, `(A⁻¹)ᵢᵢ` is the squared norm of column `i` of `L⁻¹`.
    pub(super) fn posterior_variances_with(&self, gram: &DMatrix<f64>, sc: &Scaled, sigma2: f64) -> Vec<f64> {
        let n = sc.s.len();
        let a = self.posterior_precision(gram, sigma2);
        let diag: Vec<f64> = match a.clone().cholesky() {
            Some(ch) => {
                let mut y = DMatrix::zeros(n, n);
                lower_inverse_into(ch.l_dirty(), &mut y);
                (0..n).map(|i| y.view_range(i.., i).norm_squared()).collect()
            }
            None => {
                let inv = a.try_inverse().unwrap_or_else(|| DMatrix::zeros(n, n));
                (0..n).map(|i| inv[(i, i)]).collect()
            }
        };
        diag.iter().zip(sc.s.iter()).map(|(d, s)| d / (s * s)).collect()
    }

    /// The truncated-SVD comparator: the least-squares step over the singular
    /// directions whose data precision exceeds the prior's, the noise variance
    /// from the full least-squares residual.
    pub(super) fn truncated(&self) -> (DVector<f64>, f64, f64) {
        let r = self.dim();
        let (_, rss, dof) = self.solve(0.0);
        let s2 = rss / (self.rows_dof - dof).max(1.0);
        let eig = SymmetricEigen::new(self.g.clone());
        let mut z = DVector::zeros(r);
        let mut kept = 0.0;
        for k in 0..r {
            let v = eig.eigenvectors.column(k);
            let lam = eig.eigenvalues[k];
            if lam > s2 * v.dot(&(&self.pr * v)) && lam > 0.0 {
                z.axpy(-v.dot(&self.b) / lam, &v, 1.0);
                kept += 1.0;
            }
        }
        (z, s2, kept)
    }
}

/// The same MAP step by the SVD of the augmented system
/// `[H_r; σ Λ^{1/2} W] z ≈ −[ΔX; σ Λ^{1/2} x₀]` (QR, then the SVD of its small
/// triangular factor), on the touches' own rows `hp`, `dx` (the scaled,
/// projected `H` and `ΔX`): the SVD solver keeps them (see `solve`).
pub(super) fn augmented_svd_step(ms: &MapSystem, hp: &DMatrix<f64>, dx: &DVector<f64>, x0: &DVector<f64>, sigma2: f64) -> DVector<f64> {
    let hr = hp * &ms.w;
    let (m, n, r) = (hr.nrows(), ms.w.nrows(), ms.dim());
    let sigma = sigma2.sqrt();
    let mut aug = DMatrix::zeros(m + n, r);
    aug.rows_mut(0, m).copy_from(&hr);
    let mut rhs = DVector::zeros(m + n);
    rhs.rows_mut(0, m).copy_from(dx);
    for i in 0..n {
        let root = sigma * ms.precision[i].sqrt();
        for j in 0..r {
            aug[(m + i, j)] = root * ms.w[(i, j)];
        }
        rhs[m + i] = root * x0[i];
    }
    let qr = aug.qr();
    let mut qtb = rhs;
    qr.q_tr_mul(&mut qtb);
    let rr = qr.r();
    let svd = rr.svd(true, true);
    let tol = 1e-15 * svd.singular_values.max();
    -svd.solve(&qtb.rows(0, r).into_owned(), tol).unwrap_or_else(|_| DVector::zeros(r))
}


/// The parameters whose posterior σ (`std_dev`, the set's order) is above
/// [`LEFT_AT_PRIOR`] of the prior's, with the largest tip displacement over the
/// touches that σ would cause, largest first.
pub(super) fn left_at_prior(sys: &LinearSystem, set: &ParamSet, widths: &[f64], std_dev: &[(ParamId, f64)]) -> Vec<LeftAtPrior> {
    let mut out: Vec<LeftAtPrior> = set
        .iter()
        .enumerate()
        .filter_map(|(i, id)| {
            let (post, pri) = (std_dev[i].1, widths[i]);
            (post > LEFT_AT_PRIOR * pri).then(|| LeftAtPrior {
                param: id,
                posterior_sigma: post,
                prior_sigma: pri,
                tip_effect_mm: (0..sys.tips.len()).map(|l| sys.tip_column(l, i).norm() * post).fold(0.0, f64::max),
            })
        })
        .collect();
    out.sort_by(|a, b| b.tip_effect_mm.total_cmp(&a.tip_effect_mm));
    out
}

/// Type-II maximum likelihood of the prior widths with the noise variance, at
/// one linearisation: the widths `start` (physical, the set's order) are
/// re-estimated by expectation–maximisation, `σ_g² = mean_{i∈g}(μᵢ² + Pᵢᵢ)`
/// over each group `g` (lengths and angles for [`PriorWidths::Evidence`], each
/// parameter for [`PriorWidths::Ard`]) with the posterior mean `μ` and
/// covariance `P` at the current widths, σ² by empirical Bayes at each; each EM
/// step raises the marginal likelihood of the touches. Parameters the data
/// cannot see at all (wholly in an unseen motion) keep their posterior at the
/// prior and so do not move their group. No width exceeds the given one
/// (`given`). Returns the widths and σ².
#[allow(clippy::too_many_arguments)]
pub(super) fn evidence_widths(rule: PriorWidths, sys: &LinearSystem, sc: &Scaled, set: &ParamSet, given: &[f64], start: &[f64], total: &DVector<f64>, eliminated: usize, sigma2: Option<f64>, iterations: usize) -> (Vec<f64>, f64) {
    let (widths, v, _) = evidence_widths_system(rule, sys, sc, set, given, start, total, eliminated, sigma2, iterations);
    (widths, v)
}

/// [`evidence_widths`], with the MAP system at the widths it returns (what
/// `MapSystem::new` would build from them, without building it again).
#[allow(clippy::too_many_arguments)]
pub(super) fn evidence_widths_system(rule: PriorWidths, sys: &LinearSystem, sc: &Scaled, set: &ParamSet, given: &[f64], start: &[f64], total: &DVector<f64>, eliminated: usize, sigma2: Option<f64>, iterations: usize) -> (Vec<f64>, f64, MapSystem) {
    let n = start.len();
    let groups: Vec<usize> = match rule {
        PriorWidths::Ard => (0..n).collect(),
        _ => set.iter().map(|id| if id.is_length() { 0 } else { 1 }).collect(),
    };
    let ngroups = groups.iter().copied().max().map_or(0, |g| g + 1);
    let mut widths = start.to_vec();
    let mut s2 = sigma2;
    let bound: Vec<f64> = given.to_vec();
    let x0 = total.component_mul(&sc.s);
    let mut ms = MapSystem::new(sys, sc, &widths, total, eliminated);
    let gram = rnn::gram(&sc.rows);
    for _ in 0..iterations {
        ms.set_widths(sc, &widths, total);
        let (z, v, _) = ms.empirical_bayes(s2);
        s2 = Some(v);
        let mean = (&x0 + &ms.w * z).component_div(&sc.s);
        let post = ms.posterior_variances_with(&gram, sc, v);
        let (mut sum, mut count) = (vec![0.0; ngroups], vec![0.0; ngroups]);
        for i in 0..n {
            sum[groups[i]] += mean[i] * mean[i] + post[i].max(0.0);
            count[groups[i]] += 1.0;
        }
        let mut change = 0.0f64;
        for i in 0..n {
            // The given prior is the physical bound on a PUMA's errors: the
            // touches may only narrow it. Left free, a direction the touches
            // cannot see feeds its own drift back into a wider prior (noise-free
            // Table 5.4 data without the unseen motions fixed: LM slid 0.7 %
            // along the scale). A floor (1e-9 mm or rad, or the bound if that is
            // narrower) keeps the precision finite.
            let w = (sum[groups[i]] / count[groups[i]]).sqrt().clamp(1e-9f64.min(bound[i]), bound[i]);
            change = change.max((w / widths[i] - 1.0).abs());
            widths[i] = w;
        }
        if change < 1e-4 {
            break;
        }
    }
    ms.set_widths(sc, &widths, total);
    let v = ms.empirical_bayes(s2).1;
    (widths, v, ms)
}

/// `L⁻¹` of the lower-triangular `l` (its upper triangle is not read) into
/// `y` (resized if it is not square of `l`'s size), by forward substitution on
/// each column of the identity, skipping the zeros above the diagonal
/// (column-major storage: columns are contiguous).
///
/// Entry `(i, j)` is the same sequence of operations as column `j`'s forward
/// substitution on its own (updates from rows `k = j … i−1` in order, then the
/// division by `l_ii`), but the columns advance together row by row: one
/// column's substitution is a chain of dependent divisions, and the columns'
/// chains are independent, so interleaving them keeps the divider busy
/// instead of waiting on each quotient. The straightforward form is kept in
/// the tests, which hold the two bit for bit.
fn lower_inverse_into(l: &DMatrix<f64>, y: &mut DMatrix<f64>) {
    let r = l.nrows();
    if y.shape() != (r, r) {
        *y = DMatrix::zeros(r, r);
    }
    let ls = l.as_slice();
    let ys = y.as_mut_slice();
    // Cleared as a slice (a plain store loop, where the matrix's own `fill`
    // walked its elements one index pair at a time).
    ys.fill(0.0);
    for j in 0..r {
        ys[j * r + j] = 1.0;
    }
    for k in 0..r {
        let lk = &ls[k * r..(k + 1) * r];
        let (pivot, below) = (lk[k], &lk[k + 1..]);
        // Row k is final in every column j ≤ k once divided by l_kk; its
        // multiple of column k of L leaves the rows below.
        for j in 0..=k {
            let col = &mut ys[j * r..(j + 1) * r];
            let v = col[k] / pivot;
            col[k] = v;
            for (yi, li) in col[k + 1..].iter_mut().zip(below) {
                *yi -= v * li;
            }
        }
    }
}

/// `tr(Yᵀ Y G)` for a lower-triangular `Y` and a symmetric `G`:
/// `Σᵢⱼ (yᵢ · yⱼ) Gᵢⱼ` over the columns `yᵢ` of `Y`, which for `i < j` overlap
/// only from row `j` on.
///
/// Each dot product sums its rows in order and the sums are taken in the order
/// of `i`, as the straightforward loop does (kept in the tests, held bit for
/// bit); four dot products of one `j` run side by side, each its own chain of
/// additions, so that they overlap instead of each waiting on its last sum.
fn trace_congruence(y: &DMatrix<f64>, g: &DMatrix<f64>) -> f64 {
    let r = y.nrows();
    let ys = y.as_slice();
    let col = |i: usize| &ys[i * r..(i + 1) * r];
    let mut t = 0.0;
    for j in 0..r {
        let yj = &col(j)[j..];
        let mut off = 0.0;
        let mut i = 0;
        while i + 4 <= j {
            let (c0, c1, c2, c3) = (&col(i)[j..], &col(i + 1)[j..], &col(i + 2)[j..], &col(i + 3)[j..]);
            let (mut d0, mut d1, mut d2, mut d3) = (0.0, 0.0, 0.0, 0.0);
            for (k, b) in yj.iter().enumerate() {
                d0 += c0[k] * b;
                d1 += c1[k] * b;
                d2 += c2[k] * b;
                d3 += c3[k] * b;
            }
            off += d0 * g[(i, j)];
            off += d1 * g[(i + 1, j)];
            off += d2 * g[(i + 2, j)];
            off += d3 * g[(i + 3, j)];
            i += 4;
        }
        for i in i..j {
            let d: f64 = col(i)[j..].iter().zip(yj).map(|(a, b)| a * b).sum();
            off += d * g[(i, j)];
        }
        let dd: f64 = yj.iter().map(|v| v * v).sum();
        t += dd * g[(j, j)] + 2.0 * off;
    }
    t
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    /// The straightforward `L⁻¹`: column by column, each column's forward
    /// substitution to the end before the next.
    fn lower_inverse_reference(l: &DMatrix<f64>) -> DMatrix<f64> {
        let r = l.nrows();
        let mut y = DMatrix::zeros(r, r);
        let ls = l.as_slice();
        for (j, col) in y.as_mut_slice().chunks_exact_mut(r).enumerate() {
            col[j] = 1.0;
            for k in j..r {
                let lk = &ls[k * r..(k + 1) * r];
                let v = col[k] / lk[k];
                col[k] = v;
                for (yi, li) in col[k + 1..].iter_mut().zip(&lk[k + 1..]) {
                    *yi -= v * li;
                }
            }
        }
        y
    }

    /// The straightforward `tr(Yᵀ Y G)`: one dot product at a time.
    fn trace_congruence_reference(y: &DMatrix<f64>, g: &DMatrix<f64>) -> f64 {
        let r = y.nrows();
        let ys = y.as_slice();
        let col = |i: usize| &ys[i * r..(i + 1) * r];
        let mut t = 0.0;
        for j in 0..r {
            let yj = &col(j)[j..];
            let mut off = 0.0;
            for i in 0..j {
                let d: f64 = col(i)[j..].iter().zip(yj).map(|(a, b)| a * b).sum();
                off += d * g[(i, j)];
            }
            let dd: f64 = yj.iter().map(|v| v * v).sum();
            t += dd * g[(j, j)] + 2.0 * off;
        }
        t
    }

    /// A random symmetric positive definite matrix, `BᵀB + I` with `B` of
    /// uniform entries in ±1 (seeded), and its Cholesky factor.
    fn random_system(r: usize, seed: u64) -> (DMatrix<f64>, DMatrix<f64>) {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let b = DMatrix::from_fn(r + 3, r, |_, _| rng.random_range(-1.0..1.0));
        let g = b.tr_mul(&b);
        let l = (&g + DMatrix::identity(r, r)).cholesky().expect("positive definite").l_dirty().clone();
        (g, l)
    }

    /// The interleaved forms give the straightforward ones' numbers bit for bit
    /// (every size up to the 41 parameters of the largest set, and a reused,
    /// wrongly sized buffer), and `Y` is `L⁻¹` (`L Y = I` to rounding).
    #[test]
    fn interleaved_inverse_and_trace_are_the_straightforward_ones() {
        let mut y = DMatrix::zeros(3, 5);
        for r in 1..=41 {
            let (g, l) = random_system(r, 11 + r as u64);
            lower_inverse_into(&l, &mut y);
            let reference = lower_inverse_reference(&l);
            assert!(y.iter().zip(reference.iter()).all(|(a, b)| a.to_bits() == b.to_bits()), "L⁻¹ of size {r}");
            let ly = l.lower_triangle() * &y;
            assert!((ly - DMatrix::identity(r, r)).amax() < 1e-12, "L L⁻¹ = I at size {r}");
            assert_eq!(trace_congruence(&y, &g).to_bits(), trace_congruence_reference(&y, &g).to_bits(), "trace at size {r}");
        }
    }
}
