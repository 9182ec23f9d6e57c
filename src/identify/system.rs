//! The linear identification system `H Δρ + ΔX = 0` (thesis Eq. 4.10, 5.9)
//! and the error models that build it: what every solver of
//! [`solve`](super::solve) reads.

use crate::kinematics::{ParamSet, Robot};
use nalgebra::{DMatrix, DVector, Dyn, MatrixView, U1, U3, Vector3};

/// The linear identification system `H Δρ + ΔX = 0` (Eq. 4.10, 5.9) at one
/// kinematic model, with the kinematics it was built from.
#[derive(Debug, Clone, Default)]
pub struct LinearSystem {
    pub h: DMatrix<f64>,
    pub dx: DVector<f64>,
    /// The tip position at each observation, as the linearisation computed it.
    pub tips: Vec<Vector3<f64>>,
    /// The position rows of each observation's special Jacobian (reused by the
    /// unseen-motion analysis): observation `l`'s 3 × n block, column by
    /// column, at `3 n l .. 3 n (l + 1)`. Read it with
    /// [`tip_jacobian`](Self::tip_jacobian), write it with
    /// [`set_tip`](Self::set_tip).
    pub tip_jacobians: Vec<f64>,
}

impl LinearSystem {
    pub fn rms(&self) -> f64 {
        if self.dx.is_empty() { 0.0 } else { self.dx.norm() / (self.dx.len() as f64).sqrt() }
    }

    /// The number of parameters (columns of `H`).
    pub fn parameters(&self) -> usize {
        self.h.ncols()
    }

    /// The position rows of observation `l`'s special Jacobian (3 × n).
    pub fn tip_jacobian(&self, l: usize) -> MatrixView<'_, f64, U3, Dyn, U1, U3> {
        let n = self.parameters();
        MatrixView::from_slice_generic(&self.tip_jacobians[3 * n * l..3 * n * (l + 1)], U3, Dyn(n))
    }

    /// The largest tip motion a parameter step `d` gives any observation, mm:
    /// `max_l ‖J_l d‖` (what the trust region bounds).
    pub fn largest_tip_motion(&self, d: &DVector<f64>) -> f64 {
        (0..self.tips.len()).map(|l| (self.tip_jacobian(l) * d).norm()).fold(0.0, f64::max)
    }

    /// Column `c` of observation `l`'s position Jacobian.
    #[inline(always)]
    pub fn tip_column(&self, l: usize, c: usize) -> Vector3<f64> {
        let k = 3 * (self.parameters() * l + c);
        Vector3::new(self.tip_jacobians[k], self.tip_jacobians[k + 1], self.tip_jacobians[k + 2])
    }

    /// Sizes the system for `equations` rows, `parameters` columns and
    /// `observations` tips, keeping the buffers' allocations where they fit
    /// (nothing is allocated or cleared when the sizes are unchanged). The
    /// contents are left for the caller to overwrite.
    pub fn reset(&mut self, equations: usize, parameters: usize, observations: usize) {
        if self.h.shape() != (equations, parameters) {
            self.h = DMatrix::zeros(equations, parameters);
        }
        if self.dx.len() != equations {
            self.dx = DVector::zeros(equations);
        }
        self.tips.resize(observations, Vector3::zeros());
        self.tip_jacobians.resize(3 * parameters * observations, 0.0);
    }

    /// Sets observation `l`'s tip and the position rows of its special
    /// Jacobian, column by column (as many as `H` has columns).
    #[inline]
    pub fn set_tip(&mut self, l: usize, tip: Vector3<f64>, columns: impl IntoIterator<Item = Vector3<f64>>) {
        self.tips[l] = tip;
        let n = self.parameters();
        let block = &mut self.tip_jacobians[3 * n * l..3 * n * (l + 1)];
        for (chunk, c) in block.chunks_exact_mut(3).zip(columns) {
            chunk.copy_from_slice(c.as_slice());
        }
    }
}

/// An error model: anything that gives `H` and `ΔX` for a kinematic model, where
/// `H` is the exact derivative of `ΔX`.
pub trait ErrorModel {
    fn parameters(&self) -> &ParamSet;
    /// `H` and `ΔX` at `robot`, with the tips and their position Jacobians
    /// ([`LinearSystem::tips`]) for the unseen-motion analysis.
    fn linearise(&self, robot: &Robot) -> LinearSystem;
    /// [`linearise`](Self::linearise) into `sys`, reusing its buffers where
    /// the sizes fit: the outer iteration linearises into one system per
    /// solve instead of allocating (and zeroing) `H` at every iteration.
    fn linearise_into(&self, robot: &Robot, sys: &mut LinearSystem) {
        *sys = self.linearise(robot);
    }
    fn name(&self) -> String;
    /// Unknowns eliminated from the rows (a fit model's plane offsets): the
    /// residual's degrees of freedom are the rows less these and the estimate's.
    fn eliminated_unknowns(&self) -> usize {
        0
    }
}

/// The column scales, the scaled matrix and its restriction to the determined
/// directions, with the system in as few rows as it takes.
#[derive(Clone)]
pub(super) struct Scaled {
    pub(super) s: DVector<f64>,
    pub(super) hp: DMatrix<f64>,
    pub(super) gauge: Vec<DVector<f64>>,
    /// `[H_p ΔX]` in `k ≤ n + 1` rows with the same inner products: the
    /// triangular factor `R` of `[H_p ΔX] = Q R` when there are more rows than
    /// that (`compact`), else the rows themselves. `‖H_p x + ΔX‖ = ‖R_H x + r_ΔX‖`
    /// and `H_pᵀH_p = R_HᵀR_H`, so every product of one linearisation after the
    /// one QR (the MAP step, the evidence loop, the trial residuals, the
    /// posterior) costs powers of `n`, not `m · n²`.
    pub(super) rows: DMatrix<f64>,
    pub(super) rows_dx: DVector<f64>,
    pub(super) compact: bool,
}
