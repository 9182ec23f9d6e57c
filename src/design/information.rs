//! The information model of a design and the greedy choice on it (see the
//! module notes of [`super`]): each touch's row `nᵀ G_k` of the plane-fit
//! model (thesis Eq. 5.1, 5.9, the position rows of Eq. 3.30–3.33) with its
//! plate's offset, the prior's information, the rank-one (Sherman–Morrison)
//! D-optimal and accuracy criteria, and the predicted accuracy of a choice
//! ([`crate::identify::predict`]).

use super::candidates::{nominal_robot, plate_configuration};
use super::options::{Candidate, Criterion, DesignOptions};
use crate::agent::locations::random_location;
use crate::agent::plan::{Plan, PlanePlan};
use crate::identify::Prior;
use crate::identify::predict::{PredictedAccuracy, predict, tip_jacobian};
use crate::kinematics::inverse::{JointLimits, inverse_nearest};
use crate::kinematics::val2::Location;
use crate::kinematics::{Joints, ParamSet, Robot};
use crate::study::volumetric::{VOLUME_CONFIGURATIONS, calibration_volume};
use nalgebra::{DMatrix, DVector, Vector3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// The unknowns beside δρ: one offset per plate, the faces of a length
/// reference sharing theirs. `group[i]` is plate i's offset column.
fn offset_groups(plan: &Plan, with_references: bool) -> (Vec<usize>, usize) {
    let mut group: Vec<Option<usize>> = vec![None; plan.planes.len()];
    let mut n = 0;
    if with_references {
        for r in &plan.references {
            let [a, b] = [&r.planes[0], &r.planes[1]].map(|name| plan.planes.iter().position(|p| &p.name == name).expect("validated"));
            let g = group[a].or(group[b]).unwrap_or_else(|| {
                n += 1;
                n - 1
            });
            group[a] = Some(g);
            group[b] = Some(g);
        }
    }
    let group = group
        .into_iter()
        .map(|g| {
            g.unwrap_or_else(|| {
                n += 1;
                n - 1
            })
        })
        .collect();
    (group, n)
}

/// The identification model of a plan: the parameter set, the information a
/// touch gives and the prior.
pub struct Model {
    pub robot: Robot,
    pub set: ParamSet,
    group: Vec<usize>,
    normals: Vec<Vector3<f64>>,
    offsets: usize,
    pub noise_mm: f64,
    prior: Prior,
}

impl Model {
    pub fn new(plan: &Plan, opts: &DesignOptions) -> Self {
        let (group, offsets) = offset_groups(plan, !opts.without_references);
        Model { robot: nominal_robot(plan), set: ParamSet::probe_position(), group, normals: plan.planes.iter().map(PlanePlan::unit_normal).collect(), offsets, noise_mm: opts.noise_mm, prior: opts.prior }
    }

    fn dim(&self) -> usize {
        self.set.len() + self.offsets
    }

    /// Touch row `[nᵀ G(q), −e_g]` of a touch on plate `plane` at `q`.
    pub fn row(&self, plane: usize, q: &Joints) -> DVector<f64> {
        let g = tip_jacobian(&self.robot, &self.set, q).expect("the probe set names no link 0");
        let n = self.set.len();
        let mut r = DVector::zeros(self.dim());
        let normal = self.normals[plane];
        for c in 0..n {
            r[c] = normal.dot(&Vector3::new(g[(0, c)], g[(1, c)], g[(2, c)]));
        }
        r[n + self.group[plane]] = -1.0;
        r
    }

    /// The prior information: the identifier's on δρ, 1 m on the offsets.
    fn prior_information(&self) -> DMatrix<f64> {
        let n = self.set.len();
        DMatrix::from_fn(self.dim(), self.dim(), |i, j| {
            if i != j {
                0.0
            } else if i < n {
                self.prior.sigma(self.set.iter().nth(i).expect("in the set")).powi(-2)
            } else {
                1e-6
            }
        })
    }

    /// The posterior covariance of δρ from touches `(plane, q)`.
    pub fn covariance(&self, touches: &[(usize, Joints)]) -> DMatrix<f64> {
        let mut j = self.prior_information();
        for (p, q) in touches {
            let r = self.row(*p, q);
            j += &r * r.transpose() / self.noise_mm.powi(2);
        }
        let c = j.try_inverse().expect("the prior makes the information positive definite");
        let n = self.set.len();
        c.view((0, 0), (n, n)).into_owned()
    }
}

/// `W = (Π G)ᵀ (Π G) / N` over `volume` (the mean square tip error after
/// rigid alignment is `tr(W P)`), padded with zeros for the offsets: the
/// greedy step needs the matrix, not a figure, so it takes `predict`'s
/// aligned Jacobian itself (a test checks `tr(W P)` against `predict`'s RMS).
pub(super) fn rigid_weight(model: &Model, volume: &[Joints]) -> DMatrix<f64> {
    let n = model.set.len();
    let pg = crate::identify::predict::aligned_tip_jacobian(&model.robot, &model.set, volume).expect("a volume of configurations and a probe set that names no link 0");
    let w = pg.transpose() * &pg / volume.len() as f64;
    let mut full = DMatrix::zeros(model.dim(), model.dim());
    full.view_mut((0, 0), (n, n)).copy_from(&w);
    full
}

/// The near-plate volume: the plan's random locations on each plate (its own
/// ranges: the volume the run measures, `study::volumetric`), by the nominal
/// inverse from the plate's start joints; `VOLUME_CONFIGURATIONS` in all.
pub fn plate_volume(plan: &Plan, seed: u64, points: &std::collections::BTreeMap<String, [f64; 6]>) -> Vec<Joints> {
    let robot = nominal_robot(plan);
    let limits = JointLimits::PUMA560;
    let plates: Vec<(usize, Joints)> = plan.planes.iter().enumerate().filter_map(|(i, p)| plate_configuration(plan, p, &robot, &limits, points).map(|(_, q)| (i, q))).collect();
    let per_plate = VOLUME_CONFIGURATIONS.div_ceil(plates.len().max(1));
    let mut out = Vec::new();
    for (i, q0) in plates {
        let plane = &plan.planes[i];
        let mut got = 0;
        for k in 0..(per_plate as u64 * 4) {
            if got == per_plate {
                break;
            }
            // Streams far from the touches' (which count from 0) and from
            // study::volumetric's.
            let loc = random_location(plan, plane, 0.0, (3u64 << 40) + seed * 10_000_000 + (i as u64) * 1_000_000 + k, 0);
            if let Ok(q) = inverse_nearest(&robot, &Location::from_values(loc).to_pose(), &q0, &limits) {
                out.push(q);
                got += 1;
            }
        }
    }
    out.truncate(VOLUME_CONFIGURATIONS);
    out
}

/// The calibration touches of a per-plate list in touch order: the identifier
/// holds out the last `fraction` of each plate's (`identify::planes::split_holdout`).
pub fn calibration_part<T: Clone>(per_plate: &[Vec<T>], fraction: f64) -> Vec<Vec<T>> {
    per_plate
        .iter()
        .map(|on| {
            let held = ((on.len() as f64) * fraction.clamp(0.0, 0.9)).floor() as usize;
            on[..on.len() - held].to_vec()
        })
        .collect()
}

/// The predicted accuracy, near the plates and over the box of the touches,
/// of touches `per_plate` (their calibration part).
pub fn predicted(plan: &Plan, model: &Model, per_plate: &[Vec<Joints>], plates: &[Joints], seed: u64) -> Vec<PredictedAccuracy> {
    let cal = calibration_part(per_plate, plan.holdout_fraction);
    let touches: Vec<(usize, Joints)> = cal.iter().enumerate().flat_map(|(p, qs)| qs.iter().map(move |q| (p, *q))).collect();
    let p = model.covariance(&touches);
    let tips: Vec<Vector3<f64>> = per_plate.iter().flatten().map(|q| model.robot.fk(q).translation.vector).collect();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let boxed = calibration_volume(&model.robot, &tips, VOLUME_CONFIGURATIONS, &mut rng).configurations;
    let mut out = vec![predict("plates", &model.robot, &model.set, &p, plates, seed).expect("a volume and a finite covariance")];
    if !boxed.is_empty() {
        out.push(predict("box", &model.robot, &model.set, &p, &boxed, seed).expect("a volume and a finite covariance"));
    }
    out
}

/// Greedy selection of `opts.touches` candidates by `criterion`: first
/// `min_per_plate` on every plate (so every plate and both faces of a
/// reference are touched and held-out touches remain on each), then from all.
pub(super) fn greedy(model: &Model, cands: &[Vec<Candidate>], w: &DMatrix<f64>, criterion: Criterion, total: usize, min_per_plate: usize) -> Vec<Vec<Candidate>> {
    let flat: Vec<&Candidate> = cands.iter().flatten().collect();
    let rows: Vec<DVector<f64>> = flat.iter().map(|c| model.row(c.plane, &c.joints) / model.noise_mm).collect();
    let mut c = model.prior_information().try_inverse().expect("diagonal positive");
    let mut used = vec![false; flat.len()];
    let mut chosen: Vec<Vec<Candidate>> = vec![Vec::new(); cands.len()];
    let plates: Vec<usize> = (0..cands.len()).filter(|&p| !cands[p].is_empty()).collect();
    let mut pick = |allowed: &dyn Fn(usize) -> bool, c: &mut DMatrix<f64>, chosen: &mut Vec<Vec<Candidate>>| {
        let mut best: Option<(f64, usize, DVector<f64>)> = None;
        for (k, r) in rows.iter().enumerate() {
            if used[k] || !allowed(flat[k].plane) {
                continue;
            }
            let u = &*c * r;
            let rcr = r.dot(&u);
            let score = match criterion {
                Criterion::DOptimal => rcr,
                Criterion::Accuracy => u.dot(&(w * &u)) / (1.0 + rcr),
            };
            if best.as_ref().is_none_or(|b| score > b.0) {
                best = Some((score, k, u));
            }
        }
        let Some((_, k, u)) = best else { return false };
        let rcr = rows[k].dot(&u);
        *c -= &u * u.transpose() / (1.0 + rcr);
        used[k] = true;
        chosen[flat[k].plane].push(flat[k].clone());
        true
    };
    for _ in 0..min_per_plate {
        for &p in &plates {
            pick(&|q| q == p, &mut c, &mut chosen);
        }
    }
    while chosen.iter().map(Vec::len).sum::<usize>() < total {
        if !pick(&|_| true, &mut c, &mut chosen) {
            break;
        }
    }
    chosen
}
