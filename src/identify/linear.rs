//! The linear step of one outer iteration (thesis §4.3, §5.3): the column
//! scaling `x = S Δρ` with the unseen motions projected out, the truncated SVD
//! of the scaled matrix (Eq. 4.6) through its triangular factor, the RNN or SVD
//! step under the prior's MAP system or without it, and the trust region that
//! bounds a step's tip motion. The outer loop is [`solve`](super::solve).

use super::gauge::{self, UnseenMotion};
use super::prior::{MapSystem, augmented_svd_step, evidence_widths_system};
use super::prior::{Estimator, PriorWidths};
use super::rnn::{self, RnnRun};
use super::options::{EVIDENCE_STEPS, SolveOptions, Solver};
pub(super) use super::system::Scaled;
use super::system::{ErrorModel, LinearSystem};
use crate::kinematics::identifiability::UnseenDirection;
use crate::kinematics::{Identifiability, ParamSet};
use nalgebra::{DMatrix, DVector};

/// `H_p = H (I − g gᵀ)` for each unseen motion's scaled direction g, in
/// place: `hg = H g` (summed column by column, as the matrix–vector product
/// sums it) and the rank-one update, without the m × n product `hg gᵀ` the
/// expression would allocate.
fn project_out(hp: &mut DMatrix<f64>, gauge: &[DVector<f64>]) {
    let m = hp.nrows();
    if m == 0 {
        return;
    }
    let mut hg = vec![0.0; m];
    let columns = hp.as_mut_slice();
    for g in gauge {
        hg.fill(0.0);
        for (c, gc) in columns.chunks_exact(m).zip(g.iter()) {
            for (acc, v) in hg.iter_mut().zip(c) {
                *acc += v * gc;
            }
        }
        for (c, gc) in columns.chunks_exact_mut(m).zip(g.iter()) {
            for (v, acc) in c.iter_mut().zip(&hg) {
                *v -= acc * gc;
            }
        }
    }
}

/// The column scaling with the unseen motions projected out; `compact` also
/// makes the linearisation's one QR (`Scaled::rows`).
pub(super) fn scale_and_project(sys: &LinearSystem, motions: &[UnseenMotion], compact: bool) -> Scaled {
    scale_and_project_reusing(sys, motions, compact, None, &mut DMatrix::zeros(0, 0))
}

/// [`scale_and_project`] into the buffers of an earlier linearisation's
/// `Scaled` (`kept`, its `H_p`) and a kept QR work matrix (`work`, `[H_p ΔX]`
/// and then its Householder reflections): the outer iteration's m × n
/// matrices are allocated once per solve instead of at every iteration. The
/// same operations in the same order as the fresh form, so the same numbers.
pub(super) fn scale_and_project_reusing(sys: &LinearSystem, motions: &[UnseenMotion], compact: bool, kept: Option<Scaled>, work: &mut DMatrix<f64>) -> Scaled {
    let n = sys.h.ncols();
    // A column that is numerically zero (a parameter the constraints cannot see)
    // must not be blown up to unit norm, or its rounding noise would look like
    // information: scales have a floor of 1e-6 of the largest.
    let largest = (0..n).map(|i| sys.h.column(i).norm()).fold(0.0, f64::max);
    let floor = if largest > 0.0 { 1e-6 * largest } else { 1.0 };
    let s = DVector::from_iterator(n, (0..n).map(|i| sys.h.column(i).norm().max(floor)));
    let mut hp = match kept {
        Some(k) if k.hp.shape() == sys.h.shape() => k.hp,
        _ => DMatrix::zeros(sys.h.nrows(), n),
    };
    hp.copy_from(&sys.h);
    for (mut c, si) in hp.column_iter_mut().zip(s.iter()) {
        c /= *si;
    }
    let gauge = gauge::scaled_basis(motions, &s);
    project_out(&mut hp, &gauge);
    let m = hp.nrows();
    // The one QR of the linearisation: [H_p ΔX] = Q R (see `Scaled::rows`).
    let (rows, rows_dx, compact) = if compact && m > n + 1 {
        if work.shape() != (m, n + 1) {
            *work = DMatrix::zeros(m, n + 1);
        }
        work.columns_mut(0, n).copy_from(&hp);
        work.set_column(n, &sys.dx);
        let r = qr_r_in_place(work);
        (r.columns(0, n).into_owned(), r.column(n).into_owned(), true)
    } else {
        (hp.clone(), sys.dx.clone(), false)
    };
    Scaled { s, hp, gauge, rows, rows_dx, compact }
}

/// `R` of `a = Q R`, as `a.qr().r()` gives it, with the Householder
/// reflections made in `a` itself (left holding them, as nalgebra's `QR` keeps
/// them): `QR::new`'s loop of `householder::clear_column_unchecked` and `r()`'s
/// upper triangle with the reflections' norms on the diagonal, the same
/// operations without the matrix `qr()` consumes.
pub(super) fn qr_r_in_place(a: &mut DMatrix<f64>) -> DMatrix<f64> {
    let k = a.nrows().min(a.ncols());
    let diag: Vec<f64> = (0..k).map(|i| nalgebra::linalg::householder::clear_column_unchecked(a, i, 0, None)).collect();
    let mut r = a.rows(0, k).upper_triangle();
    r.set_partial_diagonal(diag.iter().map(|e| e.abs()));
    r
}

/// Truncated SVD of the restricted matrix: rank, singular values, basis of the
/// determined directions and of the further undetermined ones (scaled coords).
pub(super) struct Decomposition {
    pub(super) rank: usize,
    pub(super) sigma: Vec<f64>,
    pub(super) v_det: Vec<DVector<f64>>,
    pub(super) u_det: Vec<DVector<f64>>,
    pub(super) v_extra_null: Vec<DVector<f64>>,
}

pub(super) fn decompose(sc: &Scaled, tol: f64, with_u: bool) -> Decomposition {
    let n = sc.hp.ncols();
    // The SVD of the triangular factor R of H = Q R has H's singular values and
    // right singular vectors (U_H = Q U_R), at a fraction of the tall SVD's cost.
    // Without U, R is the leading block of the linearisation's own factor.
    let (r, q) = if sc.compact && !with_u { (sc.rows.rows(0, n).into_owned(), None) } else { triangular(&sc.hp, with_u) };
    let mut svd = r.svd(with_u, true);
    if let (Some(q), Some(u)) = (q, svd.u.as_ref()) {
        svd.u = Some(q * u);
    }
    let vt = svd.v_t.expect("asked for V");
    let mut order: Vec<usize> = (0..svd.singular_values.len()).collect();
    order.sort_by(|&a, &b| svd.singular_values[b].total_cmp(&svd.singular_values[a]));
    let smax = order.first().map_or(0.0, |&i| svd.singular_values[i]);
    let mut rank = 0;
    let mut sigma = Vec::new();
    let (mut v_det, mut u_det, mut null) = (Vec::new(), Vec::new(), Vec::new());
    for &i in &order {
        let sv = svd.singular_values[i];
        if sv > tol * smax && smax > 0.0 {
            rank += 1;
            sigma.push(sv);
            v_det.push(vt.row(i).transpose());
            if let Some(u) = &svd.u {
                u_det.push(u.column(i).into_owned());
            }
        } else {
            null.push(vt.row(i).transpose());
        }
    }
    // Directions the SVD did not return (fewer rows than columns) are null too.
    if vt.nrows() < n {
        let rows = vt.nrows();
        let q = vt.transpose().insert_columns(rows, n - rows, 0.0).qr().q();
        null.extend((rows..n).map(|k| q.column(k).into_owned()));
    }
    // Remove the unseen motions from the null space; what is left is further
    // undetermined.
    let mut extra: Vec<DVector<f64>> = Vec::new();
    for mut v in null {
        for g in sc.gauge.iter().chain(extra.iter()) {
            let c = g.dot(&v);
            v.axpy(-c, g, 1.0);
        }
        let nrm = v.norm();
        if nrm > 1e-6 {
            extra.push(v / nrm);
        }
    }
    Decomposition { rank, sigma, v_det, u_det, v_extra_null: extra }
}

pub(super) fn describe_null(v_scaled: &DVector<f64>, s: &DVector<f64>, set: &ParamSet) -> UnseenDirection {
    let physical: Vec<f64> = v_scaled.iter().zip(s.iter()).map(|(v, s)| v / s).collect();
    let lead = physical.iter().copied().fold(0.0f64, |m, x| if x.abs() > m.abs() { x } else { m });
    let largest = v_scaled.amax();
    let combination = set
        .iter()
        .zip(v_scaled.iter().zip(&physical))
        .filter(|(_, (vs, _))| vs.abs() > 1e-3 * largest)
        .map(|(id, (_, p))| (id, p / lead))
        .collect();
    UnseenDirection { relative_singular_value: 0.0, combination }
}

/// One step of the SVD solver (scaled coordinates).
pub(super) fn svd_step(dec: &Decomposition, dx: &DVector<f64>, n: usize) -> DVector<f64> {
    let mut x = DVector::zeros(n);
    for k in 0..dec.rank {
        x.axpy(-dec.u_det[k].dot(dx) / dec.sigma[k], &dec.v_det[k], 1.0);
    }
    x
}

pub(super) fn to_physical(x: &DVector<f64>, s: &DVector<f64>) -> DVector<f64> {
    x.component_div(s)
}

pub(super) fn max_steps(set: &ParamSet, d: &DVector<f64>) -> (f64, f64) {
    let mut l = 0.0f64;
    let mut a = 0.0f64;
    for (id, v) in set.iter().zip(d.iter()) {
        if id.is_length() { l = l.max(v.abs()) } else { a = a.max(v.abs()) }
    }
    (l, a)
}

/// Typical tip distance from the base over the observations: a collapsed arm is
/// one whose tips have moved towards the base.
pub(super) fn arm_size(sys: &LinearSystem) -> f64 {
    sys.tips.iter().map(|p| p.norm()).sum::<f64>() / sys.tips.len().max(1) as f64
}

pub(super) fn unseen(model: &dyn ErrorModel, sys: &LinearSystem, opts: &SolveOptions) -> Vec<UnseenMotion> {
    if opts.fix_unseen_motions { gauge::unseen_motions(model.parameters(), sys) } else { Vec::new() }
}

/// Scales the physical step `d` so that no touch's tip moves by more than
/// `bound_mm`; true if it was scaled.
pub(super) fn limit_step(sys: &LinearSystem, d: &mut DVector<f64>, bound_mm: f64) -> bool {
    if !(bound_mm > 0.0) || sys.tips.is_empty() {
        return false;
    }
    let largest = sys.largest_tip_motion(d);
    if largest > bound_mm {
        *d *= bound_mm / largest;
        true
    } else {
        false
    }
}

/// The physical step of one outer iteration of the RNN and SVD solvers, with
/// the noise variance it was made with (under a prior).
#[allow(clippy::too_many_arguments)]
pub(super) fn linear_step(
    model: &dyn ErrorModel,
    sys: &LinearSystem,
    sc: &Scaled,
    set: &ParamSet,
    total: &DVector<f64>,
    opts: &SolveOptions,
    sigma2_prev: Option<f64>,
    widths: &mut Vec<f64>,
    first: bool,
    first_rnn: &mut Option<RnnRun>,
) -> (DVector<f64>, Option<f64>) {
    let n = set.len();
    let mut ro = opts.rnn;
    ro.trace_samples = if first { opts.trace_samples } else { 0 };
    // Figures 4.8 and 5.6 plot the states as parameter errors.
    let keep_run = |mut run: RnnRun, w: Option<&DMatrix<f64>>, slot: &mut Option<RnnRun>| {
        if first {
            for sample in &mut run.trace {
                let x = DVector::from_row_slice(&sample.states);
                let full = match w {
                    Some(w) => w * x,
                    None => x,
                };
                sample.states = full.iter().zip(sc.s.iter()).map(|(v, s)| v / s).collect();
            }
            *slot = Some(run);
        }
    };
    let Some(_) = &opts.prior else {
        let x = match opts.solver {
            Solver::Svd | Solver::Lm => svd_step(&decompose(sc, opts.rank_tolerance, true), &sys.dx, n),
            Solver::Rnn => {
                let run = rnn::run(&sc.hp, &sys.dx, &ro);
                let x = run.states.clone();
                keep_run(run, None, first_rnn);
                x
            }
        };
        return (to_physical(&x, &sc.s), None);
    };
    let mut sigma2_prev = sigma2_prev;
    // The evidence leaves the MAP system at the widths it found: the step is
    // made on it rather than on a second one built alike.
    let ms = if opts.prior_widths != PriorWidths::Given {
        let (w, s2, ms) = evidence_widths_system(opts.prior_widths, sys, sc, set, &given_widths(opts, set), widths, total, model.eliminated_unknowns(), sigma2_prev, EVIDENCE_STEPS);
        *widths = w;
        sigma2_prev = Some(s2);
        ms
    } else {
        MapSystem::new(sys, sc, widths, total, model.eliminated_unknowns())
    };
    let (z, sigma2) = match opts.estimator {
        Estimator::TruncatedSvd => {
            let (z, s2, _) = ms.truncated();
            (z, s2)
        }
        Estimator::Map => {
            let (z, s2, _) = ms.empirical_bayes(sigma2_prev);
            match opts.solver {
                Solver::Rnn => {
                    // Eq. 5.13 with αᵢ = σ²/σ_pᵢ²: the ridge and the prior's pull.
                    let ridge = &ms.pr * s2;
                    let pull = &ms.c * s2;
                    let run = rnn::run_with_prior_gram(&ms.hr, &ms.g, &ms.dx, &ridge, &pull, &ro);
                    let z = run.states.clone();
                    keep_run(run, Some(&ms.w), first_rnn);
                    (z, s2)
                }
                Solver::Svd | Solver::Lm => {
                    let x0 = total.component_mul(&sc.s);
                    let _ = z;
                    (augmented_svd_step(&ms, &sc.hp, &sys.dx, &x0, s2), s2)
                }
            }
        }
    };
    (to_physical(&(&ms.w * z), &sc.s), Some(sigma2))
}

/// The given prior's widths of `set` (empty without a prior).
pub(super) fn given_widths(opts: &SolveOptions, set: &ParamSet) -> Vec<f64> {
    opts.prior.map(|p| p.widths(set)).unwrap_or_default()
}

/// The triangular factor of `h = Q R` (and Q if asked); a matrix with fewer rows
/// than columns is returned as it is.
pub(super) fn triangular(h: &DMatrix<f64>, with_q: bool) -> (DMatrix<f64>, Option<DMatrix<f64>>) {
    if h.nrows() <= h.ncols() {
        return (h.clone(), with_q.then(|| DMatrix::identity(h.nrows(), h.nrows())));
    }
    let qr = h.clone().qr();
    let q = with_q.then(|| qr.q());
    (qr.r(), q)
}

/// [`Identifiability`] of a constraint matrix, with columns that are zero up to
/// rounding (below 1e-9 of the largest: a parameter the constraints cannot see,
/// like θ1 for general planes, whose column cancels only to rounding) set to
/// exactly zero first — the analysis scales every non-zero column to unit length,
/// which would turn such rounding into an apparently well-determined direction.
pub fn identifiability(h: &DMatrix<f64>, set: &ParamSet, tolerance: f64) -> Identifiability {
    let norms: Vec<f64> = h.column_iter().map(|c| c.norm()).collect();
    let largest = norms.iter().copied().fold(0.0, f64::max);
    let mut h = h.clone();
    for (k, n) in norms.iter().enumerate() {
        if *n <= 1e-9 * largest {
            h.column_mut(k).fill(0.0);
        }
    }
    // R of H = Q R has H's singular values, right singular vectors and column
    // norms: analyse the small square factor instead of the tall matrix (made
    // in the copy above, as `triangular` would make it in a second copy).
    let r = if h.nrows() <= h.ncols() { h } else { qr_r_in_place(&mut h) };
    Identifiability::analyse(&r, set, tolerance)
}

#[cfg(test)]
mod tests {
    use super::*;
    use super::super::gauge::Motion;
    use crate::kinematics::ParamVector;
    use rand::{Rng, SeedableRng};

    /// The fresh form the reusing one replaced: `H` cloned, `[H_p ΔX]`
    /// allocated and handed to `qr()`.
    fn scale_and_project_reference(sys: &LinearSystem, motions: &[UnseenMotion], compact: bool) -> Scaled {
        let n = sys.h.ncols();
        let largest = (0..n).map(|i| sys.h.column(i).norm()).fold(0.0, f64::max);
        let floor = if largest > 0.0 { 1e-6 * largest } else { 1.0 };
        let s = DVector::from_iterator(n, (0..n).map(|i| sys.h.column(i).norm().max(floor)));
        let mut hp = sys.h.clone();
        for (mut c, si) in hp.column_iter_mut().zip(s.iter()) {
            c /= *si;
        }
        let gauge = gauge::scaled_basis(motions, &s);
        project_out(&mut hp, &gauge);
        let m = hp.nrows();
        let (rows, rows_dx, compact) = if compact && m > n + 1 {
            let mut a = DMatrix::zeros(m, n + 1);
            a.columns_mut(0, n).copy_from(&hp);
            a.set_column(n, &sys.dx);
            let r = a.qr().r();
            (r.columns(0, n).into_owned(), r.column(n).into_owned(), true)
        } else {
            (hp.clone(), sys.dx.clone(), false)
        };
        Scaled { s, hp, gauge, rows, rows_dx, compact }
    }

    fn bits<'a>(v: impl IntoIterator<Item = &'a f64>) -> Vec<u64> {
        v.into_iter().map(|x| x.to_bits()).collect()
    }

    /// A system of `m` rows over the probe-position set with entries uniform
    /// in ±1 (seeded; one column a thousandth of the others, as a poorly seen
    /// parameter's is), and two motions of random directions to project out.
    fn random_system(m: usize, seed: u64) -> (LinearSystem, Vec<UnseenMotion>) {
        let set = ParamSet::probe_position();
        let n = set.len();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let mut h = DMatrix::from_fn(m, n, |_, _| rng.random_range(-1.0..1.0));
        h.column_mut(n / 2).scale_mut(1e-3);
        let dx = DVector::from_fn(m, |_, _| rng.random_range(-1.0..1.0));
        let motions = [Motion::ShiftX, Motion::RotationZ]
            .into_iter()
            .map(|motion| UnseenMotion {
                motion,
                description: String::new(),
                direction: ParamVector::new(set.clone(), (0..n).map(|_| rng.random_range(-1.0..1.0)).collect()),
                max_tip_displacement_mm: 0.0,
                report_unit: String::new(),
                visibility: 0.0,
            })
            .collect();
        (LinearSystem { h, dx, ..Default::default() }, motions)
    }

    /// The reusing scaling gives the fresh one's numbers bit for bit, from
    /// one system to the next through the same kept buffers (a wrongly sized
    /// work matrix first, then changed sizes, the loose rows, and a system
    /// with too few rows for the compact ones).
    #[test]
    fn reused_scaling_buffers_give_the_fresh_forms_numbers() {
        let n = ParamSet::probe_position().len();
        let mut kept: Option<Scaled> = None;
        let mut work = DMatrix::zeros(2, 3);
        for (seed, (m, compact)) in [(300, true), (300, true), (300, false), (300, true), (n + 1, true), (180, true), (180, true)].into_iter().enumerate() {
            let (sys, motions) = random_system(m, seed as u64);
            let want = scale_and_project_reference(&sys, &motions, compact);
            let got = scale_and_project_reusing(&sys, &motions, compact, kept.take(), &mut work);
            assert_eq!(got.compact, want.compact, "system {seed}");
            assert_eq!(got.rows.shape(), want.rows.shape(), "system {seed}");
            assert_eq!(bits(got.s.iter()), bits(want.s.iter()), "system {seed}: scales");
            assert_eq!(bits(got.hp.iter()), bits(want.hp.iter()), "system {seed}: H_p");
            assert_eq!(bits(got.rows.iter()), bits(want.rows.iter()), "system {seed}: R");
            assert_eq!(bits(got.rows_dx.iter()), bits(want.rows_dx.iter()), "system {seed}: r_ΔX");
            assert_eq!(bits(got.gauge.iter().flatten()), bits(want.gauge.iter().flatten()), "system {seed}: gauge");
            kept = Some(got);
        }
    }

    /// The in-place `R` is `qr().r()`'s, bit for bit, for tall, square and
    /// wide matrices (the last two have nothing to compact, but the function
    /// is general).
    #[test]
    fn in_place_triangular_factor_is_the_qr_ones() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        for (m, n) in [(40, 7), (8, 8), (3, 5), (1, 1), (0, 3)] {
            let a = DMatrix::from_fn(m, n, |_, _| rng.random_range(-1.0..1.0));
            let want = a.clone().qr().r();
            let got = qr_r_in_place(&mut a.clone());
            assert_eq!(got.shape(), want.shape(), "{m} × {n}");
            assert_eq!(bits(got.iter()), bits(want.iter()), "{m} × {n}");
        }
    }
}
