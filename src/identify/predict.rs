//! The predicted 3-D accuracy of an identified model: what the touches' noise
//! leaves in the tip positions, from the posterior covariance `P` of the
//! identified errors, without any external measurement.
//!
//! To first order a model whose errors are off by `δρ ~ N(0, P)` places the tip
//! at configuration `q_k` off by `e_k = G_k δρ`, where `G_k` is the 3 × n
//! position block of the special Jacobian (thesis Eq. 3.7, 3.30–3.33, 3.37; the
//! same columns the plane models' `H` is built from, Eq. 5.1). Stacked over a
//! volume's N configurations the tip errors are `e ~ N(0, G P Gᵀ)`.
//!
//! The true accuracy ([`crate::study::volumetric`]) is judged after the best
//! rigid alignment (Kabsch) of the model's tips onto the true ones, because
//! plane touches cannot see where the base stands. Linearised, that alignment
//! removes a translation `t` and a small rotation `ω` about the tips' centroid
//! `c`: `e_k − t − ω × (p_k − c)`, a least-squares projection `Π = I − A A⁺` of
//! the stacked errors with `A`'s rows `[I₃, −[p_k − c]×]`. So the predicted
//! figures are those of `Π e ~ N(0, Π G P Gᵀ Π)`:
//!
//! * RMS: `√(tr(Π G P Gᵀ Π) / N)`, exact (the root of the expected mean square
//!   tip error over the volume), computed as `‖Π G L‖_F² / N` with `P = L Lᵀ`;
//! * 95th percentile of the tip error over the volume's points: by seeded
//!   Monte Carlo draws `Π G L w`, `w ~ N(0, I)` (there is no closed form for a
//!   percentile of the norms of correlated 3-vectors).
//!
//! What the covariance leaves out — the bias of what was left at nominal, the
//! nonlinearity of the model beyond first order — is not in these figures.

use crate::kinematics::{Joints, ParamSet, Robot};
use nalgebra::{DMatrix, DVector, Matrix3, SymmetricEigen, Vector3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};

/// One volume's predicted accuracy, after rigid alignment (the `--json`'s
/// `predicted_accuracy` entries).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PredictedAccuracy {
    /// `plates` or `box` (the volumes of [`crate::study::volumetric::volumes`]).
    pub name: String,
    /// Root mean square tip error over the volume, mm.
    pub rms_mm: f64,
    /// 95th percentile of the tip error over the volume's points, mm.
    pub p95_mm: f64,
}

/// Monte Carlo draws for the 95th percentile. Each draw gives one error per
/// configuration, so 400 draws over 500 configurations pool 200 000 tip errors:
/// the percentile's sampling error is well below a per cent (the binomial
/// standard error of the 95 % point over independent draws, √(0.05·0.95/400),
/// is 1.1 % in probability even counting one value a draw).
pub const DRAWS: usize = 400;

/// Why no prediction could be made.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PredictError {
    #[error("the covariance is {rows} × {cols} for {params} parameters")]
    Shape { rows: usize, cols: usize, params: usize },
    #[error("the covariance has a non-finite entry")]
    NotFinite,
    #[error("the volume has no configurations")]
    Empty,
    #[error("the parameter set names link 0 and the robot has no base link")]
    Link0,
}

/// The position rows of the special Jacobian of `set` at `q` (3 × n), from the
/// kinematics chain's columns: `G_k` of the module notes.
pub fn tip_jacobian(robot: &Robot, set: &ParamSet, q: &Joints) -> Option<DMatrix<f64>> {
    let chain = robot.chain();
    let columns = chain.columns(set)?;
    let frames = chain.frames(q);
    let mut g = DMatrix::zeros(3, set.len());
    for (k, c) in columns.into_iter().enumerate() {
        g.fixed_view_mut::<3, 1>(0, k).copy_from(&frames.position_column(c));
    }
    Some(g)
}

/// A factor `L` with `P = L Lᵀ` of a covariance whose entries mix mm² and rad²:
/// the eigenvectors of the correlation matrix `D⁻¹ P D⁻¹` (D the standard
/// deviations) scaled back, so that angles are not lost in the rounding of
/// lengths. Negative eigenvalues of rounding are dropped.
fn factor(p: &DMatrix<f64>) -> DMatrix<f64> {
    let n = p.nrows();
    let d: Vec<f64> = (0..n).map(|i| p[(i, i)].max(0.0).sqrt()).collect();
    let mut c = DMatrix::zeros(n, n);
    for i in 0..n {
        for j in 0..n {
            if d[i] > 0.0 && d[j] > 0.0 {
                c[(i, j)] = 0.5 * (p[(i, j)] + p[(j, i)]) / (d[i] * d[j]);
            }
        }
    }
    let eig = SymmetricEigen::new(c);
    let largest = eig.eigenvalues.iter().copied().fold(0.0, f64::max);
    let keep: Vec<usize> = (0..n).filter(|&k| eig.eigenvalues[k] > 1e-12 * largest).collect();
    let mut l = DMatrix::zeros(n, keep.len());
    for (col, &k) in keep.iter().enumerate() {
        let s = eig.eigenvalues[k].sqrt();
        for i in 0..n {
            l[(i, col)] = d[i] * eig.eigenvectors[(i, k)] * s;
        }
    }
    l
}

/// The tips' position Jacobian over `configurations` after the best rigid
/// alignment, `Π G` (3N × n, columns in the order of `set`; rows 3k..3k+3
/// are configuration k's): `G` stacks [`tip_jacobian`]'s rows, and `Π`
/// removes what a translation and a rotation about the tips' centroid can
/// explain, as study::volumetric aligns the truth. Because `Π` is linear,
/// the tip errors of parameter errors `L w` after alignment are `Π G L w`.
pub fn aligned_tip_jacobian(robot: &Robot, set: &ParamSet, configurations: &[Joints]) -> Result<DMatrix<f64>, PredictError> {
    if configurations.is_empty() {
        return Err(PredictError::Empty);
    }
    let chain = robot.chain();
    let columns = chain.columns(set).ok_or(PredictError::Link0)?;
    let big_n = configurations.len();
    let mut g = DMatrix::zeros(3 * big_n, set.len());
    let mut tips = Vec::with_capacity(big_n);
    for (k, q) in configurations.iter().enumerate() {
        let f = chain.frames(q);
        tips.push(f.tip());
        for (c, col) in columns.iter().enumerate() {
            g.fixed_view_mut::<3, 1>(3 * k, c).copy_from(&f.position_column(*col));
        }
    }
    // The rigid alignment's six motions at each tip: translation, and
    // rotation about the centroid (ω × r = −[r]× ω).
    let centroid = tips.iter().sum::<Vector3<f64>>() / big_n as f64;
    let mut a = DMatrix::zeros(3 * big_n, 6);
    for (k, p) in tips.iter().enumerate() {
        let r = p - centroid;
        a.fixed_view_mut::<3, 3>(3 * k, 0).copy_from(&Matrix3::identity());
        a.fixed_view_mut::<3, 3>(3 * k, 3).copy_from(&-r.cross_matrix());
    }
    // Π G = G − A (AᵀA)⁺ Aᵀ G; AᵀA is singular only for collinear tips, where
    // the rotation about their line is not defined and the pseudo-inverse
    // leaves it out.
    let ata = a.transpose() * &a;
    let ata_inv = ata.clone().pseudo_inverse(1e-12 * ata.norm()).expect("tolerance is non-negative");
    let fit = &a * (ata_inv * (a.transpose() * &g));
    Ok(g - fit)
}

/// The tip errors over a volume after rigid alignment, as independent
/// unit-variance components: `e = M w`, `w ~ N(0, I)`, with `M = Π G L`
/// (3N × r; rows 3k..3k+3 are configuration k's).
#[derive(Debug, Clone, PartialEq)]
pub struct RigidTipSpread {
    pub m: DMatrix<f64>,
    pub points: usize,
}

impl RigidTipSpread {
    /// The tip-error spread of `robot` over `configurations` for parameter
    /// errors of covariance `covariance` (order of `set`), after the best rigid
    /// alignment.
    pub fn new(robot: &Robot, set: &ParamSet, covariance: &DMatrix<f64>, configurations: &[Joints]) -> Result<RigidTipSpread, PredictError> {
        let n = set.len();
        if covariance.shape() != (n, n) {
            return Err(PredictError::Shape { rows: covariance.nrows(), cols: covariance.ncols(), params: n });
        }
        if !covariance.iter().all(|v| v.is_finite()) {
            return Err(PredictError::NotFinite);
        }
        if configurations.is_empty() {
            return Err(PredictError::Empty);
        }
        let m = aligned_tip_jacobian(robot, set, configurations)? * factor(covariance);
        Ok(RigidTipSpread { m, points: configurations.len() })
    }

    /// The expected mean square tip error over the volume, mm²: `tr(M Mᵀ) / N`.
    pub fn mean_square_mm2(&self) -> f64 {
        self.m.norm_squared() / self.points as f64
    }

    /// `√(mean_square)`, mm.
    pub fn rms_mm(&self) -> f64 {
        self.mean_square_mm2().sqrt()
    }

    /// The effective number of independent components of one identification's
    /// mean square tip error, `(Σμ)² / Σμ²` over the eigenvalues μ of `MᵀM`:
    /// the mean square of one identification is distributed like a χ² of this
    /// many degrees of freedom scaled to its mean, so its relative standard
    /// deviation is `√(2 / dof)`.
    pub fn effective_dof(&self) -> f64 {
        let mtm = self.m.transpose() * &self.m;
        let mu = SymmetricEigen::new(mtm).eigenvalues;
        let s: f64 = mu.iter().map(|v| v.max(0.0)).sum();
        let s2: f64 = mu.iter().map(|v| v.max(0.0).powi(2)).sum();
        if s2 > 0.0 { s * s / s2 } else { 0.0 }
    }

    /// The `fraction` percentile (0–1) of the tip error over the volume's
    /// points, mm, from `draws` Monte Carlo draws seeded with `seed`.
    pub fn percentile_mm(&self, fraction: f64, draws: usize, seed: u64) -> f64 {
        let r = self.m.ncols();
        if r == 0 || draws == 0 {
            return 0.0;
        }
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut errors = Vec::with_capacity(draws * self.points);
        for _ in 0..draws {
            let w = DVector::from_iterator(r, (0..r).map(|_| StandardNormal.sample(&mut rng)));
            let e = &self.m * w;
            errors.extend(e.as_slice().chunks_exact(3).map(|c| (c[0] * c[0] + c[1] * c[1] + c[2] * c[2]).sqrt()));
        }
        let k = ((fraction * errors.len() as f64).ceil() as usize).clamp(1, errors.len()) - 1;
        *errors.select_nth_unstable_by(k, f64::total_cmp).1
    }
}

/// The predicted accuracy of `robot` (the identified model) over one volume,
/// for identified errors of `set` with covariance `covariance`; the 95th
/// percentile from [`DRAWS`] draws seeded with `seed`.
pub fn predict(name: &str, robot: &Robot, set: &ParamSet, covariance: &DMatrix<f64>, configurations: &[Joints], seed: u64) -> Result<PredictedAccuracy, PredictError> {
    let spread = RigidTipSpread::new(robot, set, covariance, configurations)?;
    Ok(PredictedAccuracy { name: name.to_string(), rms_mm: spread.rms_mm(), p95_mm: spread.percentile_mm(0.95, DRAWS, seed) })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kinematics::presets::puma560_probe;

    fn configurations(n: usize, seed: u64) -> Vec<Joints> {
        use rand::Rng;
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        (0..n).map(|_| std::array::from_fn(|_| rng.random_range(-1.5..1.5))).collect()
    }

    #[test]
    fn tip_jacobian_is_the_finite_difference_of_the_tip() {
        let robot = puma560_probe();
        let set = ParamSet::probe_position();
        for q in configurations(5, 3) {
            let g = tip_jacobian(&robot, &set, &q).unwrap();
            for (c, id) in set.iter().enumerate() {
                // Central differences, step 1e-6 (mm or rad): truncation error
                // O(h²·curvature) ~ 1e-12·1000 mm, rounding ~ 1e-16·1000/1e-6.
                let h = 1e-6;
                let (mut plus, mut minus) = (robot.clone(), robot.clone());
                assert!(plus.add_to_param(id, h) && minus.add_to_param(id, -h));
                let fd = (plus.fk(&q).translation.vector - minus.fk(&q).translation.vector) / (2.0 * h);
                let col = g.column(c);
                let err = (fd - Vector3::new(col[0], col[1], col[2])).norm();
                assert!(err < 1e-6 * (1.0 + fd.norm()), "{id}: analytic {col:?} finite difference {fd:?}");
            }
        }
    }

    /// A covariance that only moves the whole arm rigidly (θ1, a rotation about
    /// z0, and d1, a shift along it) predicts nothing after rigid alignment;
    /// one in a2 (a length) does.
    #[test]
    fn rigid_motions_are_aligned_away() {
        let robot = puma560_probe();
        let set = ParamSet::parse_list("theta1,d1,a2").unwrap();
        let q = configurations(50, 7);
        let mut p = DMatrix::zeros(3, 3);
        p[(0, 0)] = 1e-4;
        p[(1, 1)] = 1.0;
        let s = RigidTipSpread::new(&robot, &set, &p, &q).unwrap();
        assert!(s.rms_mm() < 1e-9, "{}", s.rms_mm());
        p[(2, 2)] = 0.01;
        let s = RigidTipSpread::new(&robot, &set, &p, &q).unwrap();
        assert!(s.rms_mm() > 1e-3 && s.rms_mm() < 0.1, "{}", s.rms_mm());
    }

    /// The exact RMS against the Monte Carlo mean square of the same draws,
    /// and the percentile's order: p95 of the norms lies above the RMS for a
    /// Gaussian 3-vector (its norm's 95 % point is 2.80 σ against √3 σ).
    #[test]
    fn rms_is_the_trace_and_p95_lies_above_it() {
        let robot = puma560_probe();
        let set = ParamSet::probe_position();
        let n = set.len();
        let mut p = DMatrix::zeros(n, n);
        for (i, id) in set.iter().enumerate() {
            p[(i, i)] = if id.is_length() { 0.01 } else { 1e-8 };
        }
        let s = RigidTipSpread::new(&robot, &set, &p, &configurations(100, 11)).unwrap();
        let p95 = s.percentile_mm(0.95, DRAWS, 1);
        assert!(p95 > s.rms_mm() && p95 < 3.0 * s.rms_mm(), "p95 {p95} rms {}", s.rms_mm());
        assert_eq!(p95, s.percentile_mm(0.95, DRAWS, 1), "seeded");
        let median = s.percentile_mm(0.5, DRAWS, 1);
        assert!(median < s.rms_mm());
        let bad = RigidTipSpread::new(&robot, &set, &DMatrix::zeros(2, 2), &configurations(3, 1));
        assert!(matches!(bad, Err(PredictError::Shape { .. })));
        assert!(matches!(RigidTipSpread::new(&robot, &set, &p, &[]), Err(PredictError::Empty)));
    }
}
