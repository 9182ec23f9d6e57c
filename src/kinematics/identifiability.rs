//! Identifiability of an aggregated identification Jacobian (thesis Theorem 3.1):
//! singular values, condition number, numerical rank, and the parameter
//! combinations the data cannot see.
//!
//! Parameters mix millimetres and radians, so the columns are first scaled to
//! unit length: the rank and the unseen directions are then properties of the
//! parameterisation and the data, not of the units. The condition number of the
//! unscaled matrix is reported too, since that is the figure the thesis quotes
//! (3.2e17 for the standard D-H model, footnote 3 of Chapter 4).

use super::params::{ParamId, ParamSet};
use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

/// Default relative threshold below which a singular value of the column-scaled
/// matrix counts as zero. Well above rounding (1e-16 · √n) and well below the
/// weakest genuinely identifiable direction of the thesis's data (≈1e-4).
pub const DEFAULT_RANK_TOLERANCE: f64 = 1e-8;

/// A direction in parameter space that the data cannot determine.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct UnseenDirection {
    /// Relative singular value σ/σ_max of the scaled matrix.
    pub relative_singular_value: f64,
    /// The combination in physical units (mm and rad), scaled so that its largest
    /// physical term is +1; terms below 1e-3 of the largest (in scaled units) are
    /// dropped.
    pub combination: Vec<(ParamId, f64)>,
}

impl UnseenDirection {
    /// A readable form of the combination, e.g. `+1.000·d2 -1.000·d3`.
    pub fn describe(&self) -> String {
        let terms: Vec<String> = self.combination.iter().map(|(id, c)| format!("{c:+.3}·{id}")).collect();
        terms.join(" ")
    }
}

/// The identifiability diagnosis of an identification Jacobian.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Identifiability {
    pub parameters: ParamSet,
    /// Singular values of the column-scaled matrix, largest first.
    pub singular_values: Vec<f64>,
    /// σ_max / σ_min of the column-scaled matrix (∞ if σ_min is 0).
    pub condition_number: f64,
    /// σ_max / σ_min of the matrix as given, in its own units.
    pub raw_condition_number: f64,
    /// Number of singular values above the tolerance.
    pub rank: usize,
    pub tolerance: f64,
    /// One entry per singular value at or below the tolerance.
    pub unseen: Vec<UnseenDirection>,
}

impl Identifiability {
    /// Analyses `jacobian` (rows: observations, columns: `set`).
    pub fn analyse(jacobian: &DMatrix<f64>, set: &ParamSet, tolerance: f64) -> Self {
        let n = jacobian.ncols();
        assert_eq!(n, set.len(), "identifiability: {} columns for {} parameters", n, set.len());
        let raw_condition_number = condition(&singular_values(jacobian));

        let scales = DVector::from_iterator(n, jacobian.column_iter().map(|c| {
            let norm = c.norm();
            if norm > 0.0 { norm } else { 1.0 }
        }));
        let mut scaled = jacobian.clone();
        for (mut c, s) in scaled.column_iter_mut().zip(scales.iter()) {
            c /= *s;
        }
        // A thin SVD of the tall matrix itself: going through the normal matrix
        // JᵀJ would square the condition number and lose the weak directions.
        let svd = scaled.svd(false, true);
        let v_t = svd.v_t.expect("SVD was asked for V");
        let mut order: Vec<usize> = (0..svd.singular_values.len()).collect();
        order.sort_by(|&a, &b| svd.singular_values[b].total_cmp(&svd.singular_values[a]));
        let s_max = order.first().map_or(0.0, |&i| svd.singular_values[i]);
        let threshold = tolerance * s_max;

        // Basis of the numerical null space, in scaled coordinates.
        let mut null_basis: Vec<(f64, DVector<f64>)> = order
            .iter()
            .filter(|&&i| svd.singular_values[i] <= threshold)
            .map(|&i| (svd.singular_values[i] / s_max, v_t.row(i).transpose()))
            .collect();
        if v_t.nrows() < n {
            // Fewer observations than parameters: the complement of V's rows is
            // unseen too. QR of [Vᵀ | 0] gives an orthonormal basis whose last
            // columns span it.
            let rows = v_t.nrows();
            let q = v_t.transpose().insert_columns(rows, n - rows, 0.0).qr().q();
            null_basis.extend((rows..n).map(|k| (0.0, q.column(k).into_owned())));
        }
        let mut sv: Vec<f64> = order.iter().map(|&i| svd.singular_values[i]).collect();
        sv.extend(std::iter::repeat_n(0.0, n.saturating_sub(sv.len())));
        let rank = sv.iter().filter(|&&s| s > threshold).count();

        let unseen = null_basis
            .into_iter()
            .map(|(rel, v_scaled)| {
                // Back to physical units (Δρ = v_scaled / scale), leading term ±1.
                let physical: Vec<f64> = v_scaled.iter().zip(scales.iter()).map(|(v, s)| v / s).collect();
                let lead = physical.iter().copied().fold(0.0f64, |m, x| if x.abs() > m.abs() { x } else { m });
                let largest_scaled = v_scaled.amax();
                let combination = set
                    .iter()
                    .zip(v_scaled.iter().zip(&physical))
                    .filter(|(_, (vs, _))| vs.abs() > 1e-3 * largest_scaled)
                    .map(|(id, (_, p))| (id, p / lead))
                    .collect();
                UnseenDirection { relative_singular_value: rel, combination }
            })
            .collect();

        Identifiability {
            parameters: set.clone(),
            condition_number: condition(&sv),
            raw_condition_number,
            singular_values: sv,
            rank,
            tolerance,
            unseen,
        }
    }

    pub fn is_full_rank(&self) -> bool {
        self.rank == self.parameters.len()
    }
}

fn singular_values(m: &DMatrix<f64>) -> Vec<f64> {
    let mut sv: Vec<f64> = m.clone().svd(false, false).singular_values.iter().copied().collect();
    sv.extend(std::iter::repeat_n(0.0, m.ncols().saturating_sub(sv.len())));
    sv
}

fn condition(sv: &[f64]) -> f64 {
    let max = sv.iter().copied().fold(0.0, f64::max);
    let min = sv.iter().copied().fold(f64::INFINITY, f64::min);
    if min == 0.0 { f64::INFINITY } else { max / min }
}
