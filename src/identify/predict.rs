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
//!   percentile of the norms of correlated 3-vectors);
//! * the RMS bound the verdict reads: the RMS is an expectation over
//!   identifications, and one identification's mean square tip error,
//!   `wᵀ MᵀM w / N` with `M = Π G L`, is a weighted χ², `Σ μᵢ zᵢ² / N` over the
//!   eigenvalues `μᵢ` of `MᵀM` (`zᵢ` independent standard normals). Its 95 %
//!   quantile `U²` (seeded Monte Carlo over the `μᵢ`, [`BOUND_DRAWS`]) gives
//!   "with 95 % confidence the RMS near the plates is at most `U`". One or
//!   two directions carry most of the `μᵢ` (mostly d3's: `U` is about 1.8
//!   times the expected RMS on the random and the one-arm designed plans'
//!   runs, 1.6 times on the two-arm plan's, whose arms see d3 with opposite
//!   signs), so `U` lies well above it.
//!   At most it is 1.96 times it (all the error in one direction, χ²₁).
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
    /// The RMS tip error over the volume is at most this with probability
    /// `confidence` (the quantile of one identification's mean square), mm.
    pub rms_bound_mm: f64,
    /// The probability the bound holds ([`CONFIDENCE`]).
    pub confidence: f64,
}

/// The confidence of the RMS bound the verdict reads.
pub const CONFIDENCE: f64 = 0.95;

/// Monte Carlo draws of the mean square for its quantile. The 95 % point's
/// sampling error in probability is √(0.05·0.95/20 000) = 0.15 %, which moves
/// the bound by well under a per cent of itself (the density of a weighted χ²
/// at its 95 % point is not small); each draw is r (≤ 23) normals, a few
/// milliseconds in all.
pub const BOUND_DRAWS: usize = 20_000;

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
    /// mean square tip error, `(Σμ)² / Σμ²` over its weights μ
    /// ([`Self::mean_square_weights`]; the ratio does not depend on their
    /// scale): the mean square of one identification is distributed like a χ²
    /// of this many degrees of freedom scaled to its mean, so its relative
    /// standard deviation is `√(2 / dof)`.
    pub fn effective_dof(&self) -> f64 {
        let mu = self.mean_square_weights();
        let s: f64 = mu.iter().sum();
        let s2: f64 = mu.iter().map(|v| v * v).sum();
        if s2 > 0.0 { s * s / s2 } else { 0.0 }
    }

    /// The weights of one identification's mean square tip error as a sum of
    /// independent χ²₁: the eigenvalues of `MᵀM / N` (negative rounding
    /// dropped). They sum to [`Self::mean_square_mm2`].
    pub fn mean_square_weights(&self) -> Vec<f64> {
        if self.m.ncols() == 0 {
            return Vec::new();
        }
        let mtm = self.m.transpose() * &self.m / self.points as f64;
        SymmetricEigen::new(mtm).eigenvalues.iter().map(|v| v.max(0.0)).collect()
    }

    /// The `fraction` quantile (0–1) of one identification's mean square tip
    /// error over the volume, mm², from `draws` seeded Monte Carlo draws of
    /// `Σ μᵢ zᵢ²` ([`Self::mean_square_weights`]).
    pub fn mean_square_quantile_mm2(&self, fraction: f64, draws: usize, seed: u64) -> f64 {
        let mu = self.mean_square_weights();
        if mu.is_empty() || draws == 0 {
            return 0.0;
        }
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut squares: Vec<f64> = (0..draws)
            .map(|_| {
                mu.iter()
                    .map(|m| {
                        let z: f64 = StandardNormal.sample(&mut rng);
                        m * z * z
                    })
                    .sum()
            })
            .collect();
        quantile(&mut squares, fraction)
    }

    /// The RMS bound at `confidence`: `√` of [`Self::mean_square_quantile_mm2`]
    /// from [`BOUND_DRAWS`] draws seeded with `seed`, mm.
    pub fn rms_bound_mm(&self, confidence: f64, seed: u64) -> f64 {
        self.mean_square_quantile_mm2(confidence, BOUND_DRAWS, seed).sqrt()
    }

    /// The same bound in closed form, as a check of the Monte Carlo one: the
    /// mean square as a χ² of [`Self::effective_dof`] degrees of freedom scaled
    /// to its mean (Satterthwaite), its quantile by the Wilson–Hilferty cube
    /// root normal approximation; `z` is the standard normal quantile of the
    /// confidence (1.6449 for 95 %).
    pub fn scaled_chi2_rms_bound_mm(&self, z: f64) -> f64 {
        let nu = self.effective_dof();
        if nu <= 0.0 {
            return 0.0;
        }
        let c = 2.0 / (9.0 * nu);
        let chi2_over_nu = (1.0 - c + z * c.sqrt()).max(0.0).powi(3);
        (self.mean_square_mm2() * chi2_over_nu).sqrt()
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
        quantile(&mut errors, fraction)
    }
}

/// The `fraction` quantile (0–1) of a non-empty sample: its ⌈fraction·len⌉-th
/// smallest value (reordering the sample).
fn quantile(sample: &mut [f64], fraction: f64) -> f64 {
    let k = ((fraction * sample.len() as f64).ceil() as usize).clamp(1, sample.len()) - 1;
    *sample.select_nth_unstable_by(k, f64::total_cmp).1
}

/// The predicted accuracy of `robot` (the identified model) over one volume,
/// for identified errors of `set` with covariance `covariance`; the 95th
/// percentile from [`DRAWS`] draws and the RMS bound at [`CONFIDENCE`] from
/// [`BOUND_DRAWS`], both seeded with `seed`.
pub fn predict(name: &str, robot: &Robot, set: &ParamSet, covariance: &DMatrix<f64>, configurations: &[Joints], seed: u64) -> Result<PredictedAccuracy, PredictError> {
    let spread = RigidTipSpread::new(robot, set, covariance, configurations)?;
    Ok(PredictedAccuracy {
        name: name.to_string(),
        rms_mm: spread.rms_mm(),
        p95_mm: spread.percentile_mm(0.95, DRAWS, seed),
        rms_bound_mm: spread.rms_bound_mm(CONFIDENCE, seed),
        confidence: CONFIDENCE,
    })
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

    /// The bound's quantile where the answer is known: equal weights make the
    /// mean square a scaled χ²ₖ, whose 95 % points are 3.8415 (k = 1, 1.96²)
    /// and 7.8147 (k = 3) in the χ² tables; the Monte Carlo's sampling error
    /// at 20 000 draws is about 1 % of the quantile (√(0.05·0.95/20 000) over
    /// the density there), so 3 % is its three σ.
    #[test]
    fn mean_square_quantile_is_the_chi_square_quantile_for_equal_weights() {
        for (k, table) in [(1usize, 3.8415), (3, 7.8147)] {
            let spread = RigidTipSpread { m: DMatrix::identity(3, k) * 0.1, points: 1 };
            let q = spread.mean_square_quantile_mm2(0.95, BOUND_DRAWS, 5) / 0.01;
            assert!((q / table - 1.0).abs() < 0.03, "k = {k}: {q} against the table's {table}");
            let closed = spread.scaled_chi2_rms_bound_mm(1.6449).powi(2) / 0.01;
            // Wilson–Hilferty is good to a few per cent from k = 1 up.
            assert!((closed / table - 1.0).abs() < 0.05, "k = {k}: closed form {closed} against {table}");
        }
        assert_eq!(RigidTipSpread { m: DMatrix::zeros(3, 0), points: 1 }.rms_bound_mm(0.95, 1), 0.0);
    }

    /// The bound against a brute Monte Carlo of the same spread: parameter
    /// errors drawn whole (`w ~ N(0, I)`, tip errors `M w`), each draw's mean
    /// square over the volume, its 95 % point over 10 000 draws, for a
    /// correlated covariance on the preset robot (the eigen-decomposition the
    /// bound uses is exact, so the two differ by the two Monte Carlos'
    /// sampling errors, about 1–1.5 % each). The bound lies above the RMS,
    /// and the closed form (Satterthwaite, Wilson–Hilferty) near the Monte
    /// Carlo.
    #[test]
    fn rms_bound_matches_a_brute_monte_carlo_of_the_spread() {
        use rand::Rng;
        let robot = puma560_probe();
        let set = ParamSet::probe_position();
        let n = set.len();
        let mut rng = ChaCha8Rng::seed_from_u64(21);
        // P = B Bᵀ with B random: correlated, lengths in mm, angles in rad.
        let scale: Vec<f64> = set.iter().map(|id| if id.is_length() { 0.3 } else { 0.003 }).collect();
        let b = DMatrix::from_fn(n, n, |i, _| scale[i] * rng.random_range(-1.0..1.0));
        let p = &b * b.transpose();
        let s = RigidTipSpread::new(&robot, &set, &p, &configurations(50, 13)).unwrap();
        let draws = 10_000;
        let mut brute: Vec<f64> = (0..draws)
            .map(|_| {
                let w = DVector::from_iterator(s.m.ncols(), (0..s.m.ncols()).map(|_| StandardNormal.sample(&mut rng)));
                (&s.m * w).norm_squared() / s.points as f64
            })
            .collect();
        brute.sort_by(f64::total_cmp);
        let brute_bound = brute[(0.95 * draws as f64) as usize - 1].sqrt();
        let bound = s.rms_bound_mm(CONFIDENCE, 3);
        assert!((bound / brute_bound - 1.0).abs() < 0.03, "bound {bound} brute {brute_bound}");
        let mean: f64 = brute.iter().sum::<f64>() / draws as f64;
        assert!((mean / s.mean_square_mm2() - 1.0).abs() < 0.05, "brute mean square {mean} exact {}", s.mean_square_mm2());
        assert!(bound > s.rms_mm(), "bound {bound} rms {}", s.rms_mm());
        let closed = s.scaled_chi2_rms_bound_mm(1.6449);
        assert!((closed / bound - 1.0).abs() < 0.05, "closed form {closed} Monte Carlo {bound} (dof {:.2})", s.effective_dof());
        assert_eq!(bound, s.rms_bound_mm(CONFIDENCE, 3), "seeded");
        let weights: f64 = s.mean_square_weights().iter().sum();
        assert!((weights / s.mean_square_mm2() - 1.0).abs() < 1e-9);
    }
}
