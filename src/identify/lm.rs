//! Levenberg–Marquardt's problem (the `levenberg-marquardt` crate) on the
//! nonlinear residuals of an error model, over the determined directions
//! `Δρ = W z`, with the prior's rows appended under a prior (the MAP objective
//! of [`prior`](super::prior)). The outer loop that runs it is
//! [`solve`](super::solve).

use super::system::{ErrorModel, LinearSystem};
use crate::kinematics::{ParamSet, ParamVector, Robot};
use levenberg_marquardt::LeastSquaresProblem;
use nalgebra::storage::Owned;
use nalgebra::{DMatrix, DVector, Dyn};

/// The nonlinear problem for Levenberg–Marquardt, over `Δρ = W z`.
pub(super) struct LmProblem<'a> {
    pub(super) model: &'a dyn ErrorModel,
    pub(super) start: Robot,
    pub(super) set: ParamSet,
    pub(super) w: DMatrix<f64>,
    pub(super) z: DVector<f64>,
    /// Under a prior, `σ / σ_pᵢ` per parameter: the rows `σ Δρᵢ / σ_pᵢ` appended
    /// to the residuals make the least-squares objective the MAP one.
    pub(super) prior: Option<DVector<f64>>,
    pub(super) sys: LinearSystem,
    pub(super) evaluations: usize,
}

impl LeastSquaresProblem<f64, Dyn, Dyn> for LmProblem<'_> {
    type ResidualStorage = Owned<f64, Dyn>;
    type JacobianStorage = Owned<f64, Dyn, Dyn>;
    type ParameterStorage = Owned<f64, Dyn>;

    fn set_params(&mut self, z: &DVector<f64>) {
        self.z.copy_from(z);
        let d = &self.w * z;
        let robot = self.start.perturbed(&ParamVector::new(self.set.clone(), d.iter().copied().collect())).expect("set checked");
        // Into the last evaluation's buffers (the sizes never change).
        self.model.linearise_into(&robot, &mut self.sys);
        self.evaluations += 1;
    }

    fn params(&self) -> DVector<f64> {
        self.z.clone()
    }

    fn residuals(&self) -> Option<DVector<f64>> {
        if !self.sys.dx.iter().all(|v| v.is_finite()) {
            return None;
        }
        Some(match &self.prior {
            None => self.sys.dx.clone(),
            Some(p) => {
                let d = &self.w * &self.z;
                let m = self.sys.dx.len();
                let mut r = DVector::zeros(m + p.len());
                r.rows_mut(0, m).copy_from(&self.sys.dx);
                r.rows_mut(m, p.len()).copy_from(&d.component_mul(p));
                r
            }
        })
    }

    fn jacobian(&self) -> Option<DMatrix<f64>> {
        let hw = &self.sys.h * &self.w;
        Some(match &self.prior {
            None => hw,
            Some(p) => {
                let (m, n, r) = (hw.nrows(), p.len(), self.w.ncols());
                let mut j = DMatrix::zeros(m + n, r);
                j.rows_mut(0, m).copy_from(&hw);
                for i in 0..n {
                    for k in 0..r {
                        j[(m + i, k)] = p[i] * self.w[(i, k)];
                    }
                }
                j
            }
        })
    }
}
