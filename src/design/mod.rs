//! Designing the touches before the arm moves (thesis §5.4, footnote 5: the
//! locations "can be done … through off-line planning"): from a plan's plates,
//! starts and ranges, a seeded candidate set of reachable touch locations on
//! every plate, and a choice of N of them by an optimal-design criterion on
//! the identification Jacobian of the plan's error model (Eq. 5.1, 5.9: each
//! touch's row is the plate normal times the position rows of the special
//! Jacobian, Eq. 3.30–3.33), with the predicted 3-D accuracy it expects
//! ([`crate::identify::predict`]).
//!
//! The information model is the per-touch plane fit the identifier runs by
//! default (`--model fit`): touch k on plate g gives `nᵀ G_k δρ − d_g = e_k`,
//! `e_k ~ N(0, σ²)`, with the plate's offset `d_g` an unknown of its own
//! (shared by the two faces of a length reference, whose separation is
//! known), under the identifier's prior on δρ (`identify::Prior`, σ_p 1 mm /
//! 0.01 rad) and a weak one (1 m) on the offsets. The information matrix is
//! `J = Λ + Σ r_k r_kᵀ / σ²`; its inverse's δρ block is the posterior
//! covariance the identifier reports (`(HᵀH/σ² + Λ)⁻¹`, with the offsets
//! eliminated), and `identify::predict` turns it into the predicted
//! rigid-aligned RMS near the plates.
//!
//! Two greedy criteria (each step adds the candidate that helps most, a
//! rank-one update of `C = J⁻¹`, Sherman–Morrison):
//!
//! * D-optimal: maximise `log det J`, i.e. the candidate of largest `rᵀ C r`
//!   (the classical choice of FIGAROH and robot_cal_tools);
//! * accuracy (I-optimal): minimise the predicted mean square tip error near
//!   the plates, `tr(W C) `, `W = (Π G)ᵀ(Π G)/N` over the near-plate volume
//!   after the rigid alignment Π of `identify::predict`: the candidate of
//!   largest `rᵀ C W C r / (σ² + rᵀ C r)`.
//!
//! Both are measured with `identify::predict` on the calibration touches (the
//! identifier holds out the last `holdout_fraction` of each plate's touches:
//! the held-out ones are the last chosen, each part listed in the order of
//! its roll so that no straight move between touches turns the wrist past
//! its limits), and the better is kept.
//!
//! A candidate is a location inside the plate's random x, y, z ranges, O and
//! A inside the plan's (so the probe is tilted to the plate no more than the
//! plan allows), and roll T about the probe axis over `roll_deg` either side
//! of the start's (roll does not tilt the probe; it turns the wrist joints,
//! which is what the calibration needs to see). It is kept when the nominal
//! inverse reaches it (lifted out of the approach clearance, as the cycle
//! does) in the configuration of the plate's start, from the start's joints
//! (as the controller does: VAL keeps the configuration), with every joint
//! `margin_deg` inside the PUMA 560's limits (by default the preflight's
//! `LIMIT_MARGIN_DEG`), the probe's shaft keeps the swept-path check's margin
//! from every plate not parallel to its own, and the probing steps down to
//! the deepest the search may go and the retract there stay inside the same
//! narrowed limits ([`cycle`]). Once chosen, each plate's touches are
//! checked in the order they will be made, approaches included, from where
//! the plate's search leaves the arm; a touch the controller would refuse
//! anywhere is taken out of the candidates and the choice made again.

pub mod cycle;

use crate::agent::locations::{place, random_location};
use crate::agent::plan::{Plan, PlanePlan};
use crate::agent::preflight::LIMIT_MARGIN_DEG;
use crate::agent::reach::NominalReach;
use crate::agent::sweep::SweepCheck;
use crate::identify::Prior;
use crate::identify::predict::{PredictedAccuracy, predict, tip_jacobian};
use crate::kinematics::inverse::{Configuration, JointLimits, configuration_of, inverse, inverse_nearest};
use crate::kinematics::presets::puma560_probe;
use crate::kinematics::val2::Location;
use crate::kinematics::{Joints, ParamSet, Robot};
use crate::study::volumetric::{VOLUME_CONFIGURATIONS, calibration_volume};
use nalgebra::{DMatrix, DVector, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;
pub use cycle::{CycleCheck, PERCEIVED_OFFSET_MM};

/// The criterion a design is chosen by.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Criterion {
    /// Maximise the determinant of the information matrix.
    DOptimal,
    /// Minimise the predicted RMS tip error near the plates.
    Accuracy,
}

impl Criterion {
    pub fn name(self) -> &'static str {
        match self {
            Criterion::DOptimal => "d-optimal",
            Criterion::Accuracy => "accuracy",
        }
    }
}

/// What a design is made with.
#[derive(Debug, Clone, PartialEq)]
pub struct DesignOptions {
    /// Touches in all.
    pub touches: usize,
    /// Seed of the candidate draws and the volumes.
    pub seed: u64,
    /// Candidates drawn on each plate (those out of reach are dropped).
    pub candidates_per_plate: usize,
    /// Roll about the probe axis, degrees either side of the start's.
    pub roll_deg: f64,
    /// Every joint this far inside the PUMA 560's limits, degrees.
    pub margin_deg: f64,
    /// The touch noise σ along the plate normal, mm.
    pub noise_mm: f64,
    /// The prior widths the prediction and the choice are made under: those
    /// the run's identification will use ([`THESIS_WIDTHS`], or a pilot's).
    pub prior: Prior,
    /// Where `prior` and `noise_mm` come from, for the designed plan's header.
    pub prior_source: String,
    /// `None`: both criteria, the better kept.
    pub criterion: Option<Criterion>,
    /// Plates left out of the design (by name): the fixture advice.
    pub leave_out: Vec<String>,
    /// Leave the plan's length references out.
    pub without_references: bool,
    /// The controller's taught precision points (name without `#` → joints,
    /// degrees): where a plate's `via_point` puts the arm, and so the
    /// configuration its touches are made in.
    pub points: std::collections::BTreeMap<String, [f64; 6]>,
}

/// The prior widths the design assumes without a pilot log: the RMS of thesis
/// Table 5.6's identified errors of a real PUMA 560 over its non-zero
/// entries (the eleven lengths Δa₁…Δa₆, Δd₁, Δd₃…Δd₆: 0.444 mm; the twelve
/// angles Δα₁…Δα₅, Δθ₁…Δθ₆, Δβ₂: 0.0064 rad). The run's identification
/// estimates its two widths from the touches (`--prior-widths evidence`);
/// on the designed plan's ten simulated seeds they came out at 0.47–0.53 mm
/// and 0.0063–0.0065 rad, so the design's prediction is made under the
/// widths the run will use, not under the identifier's given 1 mm / 0.01 rad.
pub const THESIS_WIDTHS: Prior = Prior { length_mm: 0.444, angle_rad: 0.0064 };

/// The prior widths and touch noise of a pilot log: the log identified as
/// `run` identifies (its plan's hold-out, the plane-fit model, the default
/// solve: evidence widths), and the two widths and the noise σ̂ it estimated.
pub fn pilot_widths(path: &std::path::Path) -> Result<(Prior, f64), DesignError> {
    use crate::identify::planes::split_holdout;
    use crate::identify::{PlaneModel, PlaneOptions, SolveOptions, identify_touches};
    let shown = path.display();
    let log = crate::touch::log::read_log::<Plan>(path).map_err(|e| DesignError::Other(format!("pilot log {shown}: {e}")))?;
    let fraction = log.header.plan.as_ref().map_or(0.0, |p| p.holdout_fraction);
    let mut all = log.touch_set();
    all.without_untouched_references();
    let (cal, _) = split_holdout(&all, fraction);
    let set = ParamSet::probe_position();
    let report = identify_touches(&puma560_probe(), &set, &cal, &PlaneOptions { model: PlaneModel::Fit, ball_radius_mm: log.header.ball_radius_mm }, &SolveOptions::default()).map_err(|e| DesignError::Other(format!("pilot log {shown}: {e}")))?;
    let widths = report.prior_sigmas.as_ref().ok_or_else(|| DesignError::Other(format!("pilot log {shown}: the identification estimated no prior widths")))?;
    let of = |length: bool| set.iter().zip(widths).find(|(id, _)| id.is_length() == length).map(|(_, w)| *w);
    let (Some(length_mm), Some(angle_rad), Some(noise)) = (of(true), of(false), report.noise_sigma_mm) else {
        return Err(DesignError::Other(format!("pilot log {shown}: too few touches to estimate the noise and the prior widths from")));
    };
    Ok((Prior { length_mm, angle_rad }, noise))
}

/// The touch noise the design assumes by default, mm: the held-out touches of
/// the default simulated run lie 0.011 mm RMS from their planes (the servo's
/// 0.002° a joint and the probe's 0.001 mm, scenario `realistic`), which is
/// the σ̂ the identifier's empirical Bayes then uses.
pub const DEFAULT_NOISE_MM: f64 = 0.011;

/// How the designed plan's header names [`THESIS_WIDTHS`] and the default noise.
pub const THESIS_SOURCE: &str = "thesis Table 5.6's RMS, touch noise of the default simulated run";

impl DesignOptions {
    pub fn new(touches: usize, seed: u64) -> Self {
        DesignOptions { touches, seed, candidates_per_plate: 1500, roll_deg: 150.0, margin_deg: LIMIT_MARGIN_DEG, noise_mm: DEFAULT_NOISE_MM, prior: THESIS_WIDTHS, prior_source: THESIS_SOURCE.to_string(), criterion: None, leave_out: Vec::new(), without_references: false, points: Default::default() }
    }
}

/// One reachable touch location.
#[derive(Debug, Clone)]
pub struct Candidate {
    pub plane: usize,
    /// On the plate as declared (what the plan lists).
    pub location: [f64; 6],
    /// The nominal inverse's joints at the placed location, rad.
    pub joints: Joints,
}

/// Why no design could be made.
#[derive(Debug, thiserror::Error)]
pub enum DesignError {
    #[error("plan {plan:?}, plate {plane:?}: {why}")]
    Plate { plan: String, plane: String, why: String },
    #[error("{0}")]
    Other(String),
}

/// One criterion's choice and what it predicts.
#[derive(Debug, Clone, Serialize)]
pub struct Choice {
    pub criterion: Criterion,
    /// `predicted[0]` near the plates, `predicted[1]` the box.
    pub predicted: Vec<PredictedAccuracy>,
    /// Touches on each plate, in the plan's order.
    pub per_plate: Vec<usize>,
    /// In touch order, each at the joints the controller will touch it in.
    #[serde(skip)]
    pub chosen: Vec<Vec<Candidate>>,
    /// Chosen candidates whose probe cycle, made in order, the controller
    /// would refuse, and which were replaced (over all rounds).
    pub refused: usize,
    /// Rounds of choosing until none was refused.
    pub rounds: usize,
}

/// Rounds of choosing again without the refused candidates before the design
/// gives up (each round takes at least one candidate out; the realistic plan
/// needs four).
const MAX_ROUNDS: usize = 40;

/// A choice in touch order ([`touch_order`], the locations as written), each
/// plate's cycle made in that order ([`CycleCheck::sequence`]) from where its
/// search leaves the arm: the touches the controller would make, at the
/// joints it makes them in, and those it would refuse (plate, location).
#[allow(clippy::type_complexity)]
fn in_touch_order(cycle: &CycleCheck, plan: &Plan, starts: &[Option<Joints>], chosen: &[Vec<Candidate>]) -> Result<(Vec<Vec<Candidate>>, Vec<(usize, [f64; 6])>), String> {
    let mut out = Vec::new();
    let mut refused = Vec::new();
    for (p, on) in chosen.iter().enumerate() {
        let ordered: Vec<Candidate> = touch_order(on, plan.holdout_fraction).into_iter().map(|c| Candidate { location: round_location(c.location), ..c }).collect();
        if ordered.is_empty() {
            out.push(ordered);
            continue;
        }
        let plane = &plan.planes[p];
        let q0 = starts[p].ok_or_else(|| format!("plate {:?}: its start is out of reach", plane.name))?;
        let locations: Vec<[f64; 6]> = ordered.iter().map(|c| c.location).collect();
        let made = cycle.sequence(plane, &locations, &q0).map_err(|e| format!("plate {:?}: where its search leaves the arm: {e}", plane.name))?;
        let mut kept = Vec::new();
        for (c, m) in ordered.into_iter().zip(made) {
            match m {
                Ok(q) => kept.push(Candidate { joints: q, ..c }),
                Err(_) => refused.push((p, c.location)),
            }
        }
        out.push(kept);
    }
    Ok((out, refused))
}

/// A finished design.
#[derive(Debug, Clone, Serialize)]
pub struct Design {
    /// The plan with every plate's `locations` (and `touches`).
    #[serde(skip)]
    pub plan: Plan,
    /// The kept choice.
    pub kept: Criterion,
    pub choices: Vec<Choice>,
    /// What the source plan's random draws predict: its split between plates
    /// scaled to the design's total, the same noise and prior.
    pub random_predicted: Vec<PredictedAccuracy>,
    /// Candidates kept on each plate.
    pub candidates: Vec<usize>,
    pub noise_mm: f64,
    pub prior: Prior,
    pub prior_source: String,
    pub margin_deg: f64,
}

impl Design {
    pub fn kept_choice(&self) -> &Choice {
        self.choices.iter().find(|c| c.criterion == self.kept).expect("the kept criterion was measured")
    }
}

/// The controller's model: the nominal PUMA 560 with the plan's TOOL.
pub fn nominal_robot(plan: &Plan) -> Robot {
    NominalReach::new(puma560_probe(), plan.tool, None).robot
}

/// The PUMA 560's joint limits narrowed by `margin_deg` on every side.
pub fn narrowed(margin_deg: f64) -> JointLimits {
    let l = JointLimits::PUMA560;
    JointLimits { min_deg: l.min_deg.map(|v| v + margin_deg), max_deg: l.max_deg.map(|v| v - margin_deg) }
}

/// The angle between the probe's axis (the TOOL frame's z) and the plate's
/// inward normal, degrees: how far the probe is tilted to the plate.
pub fn tilt_deg(location: &[f64; 6], plane: &PlanePlan) -> f64 {
    let z = Location::from_values(*location).to_pose().rotation * Vector3::z();
    z.dot(&-plane.unit_normal()).clamp(-1.0, 1.0).acos().to_degrees()
}

/// The most the plan itself tilts the probe on `plane`: over the corners of
/// its O, A ranges (T turns about the probe's axis and tilts nothing).
fn plan_tilt_deg(plane: &PlanePlan) -> f64 {
    let r = plane.random.as_array();
    let mut worst: f64 = 0.0;
    for corner in 0..4usize {
        let mut loc = plane.start;
        loc[3] += r[3][corner & 1];
        loc[4] += r[4][(corner >> 1) & 1];
        worst = worst.max(tilt_deg(&loc, plane));
    }
    worst
}

/// The configuration the arm touches `plane` in, and its joints at the start.
/// Where the plate has a `via_point` whose joints are in `points`, as the
/// collection's preflight does: from the point's joints along the clear path
/// to the start by the nominal inverse nearest them (VAL keeps the
/// configuration). Otherwise a guess: of the configurations that reach the
/// start, the one that reaches the most of a grid over the plate (ties: the
/// widest joint margin at the start).
pub fn plate_configuration(plan: &Plan, plane: &PlanePlan, robot: &Robot, limits: &JointLimits, points: &std::collections::BTreeMap<String, [f64; 6]>) -> Option<(Configuration, Joints)> {
    if let Some(q) = plane.via_point.as_ref().and_then(|p| points.get(p)) {
        let mut at: Joints = q.map(f64::to_radians);
        for via in plane.via_path(plan.motion.via_height_mm).into_iter().chain([plane.start]) {
            at = inverse_nearest(robot, &Location::from_values(via).to_pose(), &at, &JointLimits::PUMA560).ok()?;
        }
        limits.check(&at).ok()?;
        return Some((configuration_of(robot, &at), at));
    }
    let r = plane.random.as_array();
    let mut best: Option<(usize, f64, Configuration, Joints)> = None;
    for c in Configuration::ALL {
        let Ok(q0) = inverse(robot, &Location::from_values(plane.start).to_pose(), c, limits) else { continue };
        let mut reached = 0;
        for corner in 0..27usize {
            let f = [corner % 3, (corner / 3) % 3, corner / 9].map(|i| i as f64 * 0.5);
            let mut loc = plane.start;
            for k in 0..3 {
                loc[k] += r[k][0] + f[k] * (r[k][1] - r[k][0]);
            }
            if inverse_nearest(robot, &Location::from_values(place(plan, plane, 0.0, &loc)).to_pose(), &q0, limits).is_ok() {
                reached += 1;
            }
        }
        let margin = q0.iter().enumerate().map(|(i, v)| (v.to_degrees() - limits.min_deg[i]).min(limits.max_deg[i] - v.to_degrees())).fold(f64::INFINITY, f64::min);
        if best.as_ref().is_none_or(|b| (reached, margin) > (b.0, b.1)) {
            best = Some((reached, margin, c, q0));
        }
    }
    best.map(|(_, _, c, q)| (c, q))
}

/// The reachable candidates on every plate (see the module notes), seeded.
pub fn candidates(plan: &Plan, opts: &DesignOptions) -> Result<Vec<Vec<Candidate>>, DesignError> {
    let robot = nominal_robot(plan);
    let limits = narrowed(opts.margin_deg);
    let sweep = SweepCheck::new(robot.clone(), plan);
    let cycle = CycleCheck { plan, robot: &robot, limits: limits.clone() };
    let mut out = Vec::new();
    for (i, plane) in plan.planes.iter().enumerate() {
        let mut kept = Vec::new();
        if opts.leave_out.contains(&plane.name) {
            out.push(kept);
            continue;
        }
        let plate = |why: String| DesignError::Plate { plan: plan.name.clone(), plane: plane.name.clone(), why };
        let (config, q0) = plate_configuration(plan, plane, &robot, &limits, &opts.points).ok_or_else(|| plate(format!("the start {} is out of reach {}° inside the joint limits (from #{}, where it has a via point)", Location::from_values(plane.start), opts.margin_deg, plane.via_point.as_deref().unwrap_or("-"))))?;
        let max_tilt = plan_tilt_deg(plane) + 1e-9;
        let r = plane.random.as_array();
        let mut rng = ChaCha8Rng::seed_from_u64(opts.seed ^ 0x6465_7369_676e);
        rng.set_stream(i as u64);
        for _ in 0..opts.candidates_per_plate {
            let mut loc = plane.start;
            for k in 0..5 {
                if r[k][0] < r[k][1] {
                    loc[k] += rng.random_range(r[k][0]..=r[k][1]);
                } else {
                    loc[k] += r[k][0];
                }
            }
            loc[5] += rng.random_range(-opts.roll_deg..=opts.roll_deg);
            if tilt_deg(&loc, plane) > max_tilt {
                continue;
            }
            let placed = place(plan, plane, 0.0, &loc);
            let Ok(q) = inverse_nearest(&robot, &Location::from_values(placed).to_pose(), &q0, &limits) else { continue };
            if configuration_of(&robot, &q).arm != config.arm || configuration_of(&robot, &q).elbow != config.elbow {
                continue;
            }
            let qd = q.map(f64::to_degrees);
            // The shaft clear of every plate across the probe's way (a wall
            // beside the table); a parallel one (the other face of a step) is
            // below or above the touched face, as the plan's own draws are.
            let n = plane.unit_normal();
            let clear = sweep.closest_each(&qd, &qd).iter().all(|c| {
                let other = plan.planes.iter().find(|p| p.name == c.plate).map_or(Vector3::zeros(), PlanePlan::unit_normal);
                c.plate == plane.name || other.dot(&n).abs() > 0.99 || c.clearance_mm >= sweep.margin_mm
            });
            // The probing steps and the retract there, as the controller
            // will move them (the approach depends on the touch before, and is
            // checked once the order is known: `design`).
            if clear && cycle.probing(plane, &loc, &q).is_ok() {
                kept.push(Candidate { plane: i, location: loc, joints: q });
            }
        }
        if kept.is_empty() {
            return Err(plate(format!("none of {} candidate locations is reachable {}° inside the joint limits in configuration {config}", opts.candidates_per_plate, opts.margin_deg)));
        }
        out.push(kept);
    }
    Ok(out)
}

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
fn rigid_weight(model: &Model, volume: &[Joints]) -> DMatrix<f64> {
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
fn greedy(model: &Model, cands: &[Vec<Candidate>], w: &DMatrix<f64>, criterion: Criterion, total: usize, min_per_plate: usize) -> Vec<Vec<Candidate>> {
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

/// Designs the plan's touches (see the module notes).
pub fn design(plan: &Plan, opts: &DesignOptions) -> Result<Design, DesignError> {
    let cands = candidates(plan, opts)?;
    let model = Model::new(plan, opts);
    let plates = plate_volume(plan, opts.seed, &opts.points);
    if plates.is_empty() {
        return Err(DesignError::Other(format!("plan {:?}: no location of the random ranges is reachable: no volume to predict over", plan.name)));
    }
    let w = rigid_weight(&model, &plates);
    let touched = cands.iter().filter(|c| !c.is_empty()).count();
    let min_per_plate = 8.max(opts.touches / (3 * touched.max(1)));
    if opts.touches < min_per_plate * touched {
        return Err(DesignError::Other(format!("--touches {}: the design gives every plate at least {min_per_plate} touches, {} in all for {touched} plates", opts.touches, min_per_plate * touched)));
    }
    let criteria = match opts.criterion {
        Some(c) => vec![c],
        None => vec![Criterion::DOptimal, Criterion::Accuracy],
    };
    let robot = nominal_robot(plan);
    let limits = narrowed(opts.margin_deg);
    let cycle = CycleCheck { plan, robot: &robot, limits };
    let starts: Vec<Option<Joints>> = plan.planes.iter().map(|p| plate_configuration(plan, p, &robot, &limits, &opts.points).map(|(_, q)| q)).collect();
    let mut choices = Vec::new();
    for criterion in criteria {
        // The approaches depend on the order of the touches: a choice whose
        // made-in-order cycle the controller would refuse somewhere loses
        // those candidates and is chosen again.
        let mut pool = cands.clone();
        let mut refused_total = 0;
        let mut round = 0;
        let chosen = loop {
            let chosen = greedy(&model, &pool, &w, criterion, opts.touches, min_per_plate);
            let (ordered, refused) = in_touch_order(&cycle, plan, &starts, &chosen).map_err(DesignError::Other)?;
            refused_total += refused.len();
            round += 1;
            if refused.is_empty() {
                break ordered;
            }
            if round == MAX_ROUNDS {
                return Err(DesignError::Other(format!("the {} criterion: after {round} rounds of choosing again, {} chosen touches are still refused by the controller in the order they are made ({refused_total} in all): more candidates (--candidates) may help", criterion.name(), refused.len())));
            }
            for (p, loc) in refused {
                pool[p].retain(|c| round_location(c.location) != loc);
            }
        };
        let joints: Vec<Vec<Joints>> = chosen.iter().map(|on| on.iter().map(|c| c.joints).collect()).collect();
        let predicted = predicted(plan, &model, &joints, &plates, opts.seed);
        choices.push(Choice { criterion, predicted, per_plate: chosen.iter().map(Vec::len).collect(), chosen, refused: refused_total, rounds: round });
    }
    let kept = choices.iter().min_by(|a, b| a.predicted[0].rms_mm.total_cmp(&b.predicted[0].rms_mm)).expect("at least one criterion").criterion;
    // The source plan's own random draws, as many a plate as the design
    // gives it, for comparison.
    let random: Vec<Vec<Joints>> = plan
        .planes
        .iter()
        .enumerate()
        .map(|(i, plane)| {
            if opts.leave_out.contains(&plane.name) {
                return Vec::new();
            }
            let Some((_, q0)) = plate_configuration(plan, plane, &robot, &JointLimits::PUMA560, &opts.points) else { return Vec::new() };
            let first = plan.first_index(i);
            // The plan's split between plates, scaled to the design's total.
            let share = (f64::from(plan.touches_on(i)) * opts.touches as f64 / plan.total_touches() as f64).round() as u64;
            (0..share)
                .filter_map(|k| (0..=plan.max_retries).find_map(|a| inverse_nearest(&robot, &Location::from_values(random_location(plan, plane, 0.0, first + k, a)).to_pose(), &q0, &JointLimits::PUMA560).ok()))
                .collect()
        })
        .collect();
    let random_predicted = predicted(plan, &model, &random, &plates, opts.seed);
    let mut designed = plan.clone();
    let choice = choices.iter().find(|c| c.criterion == kept).expect("kept");
    for (i, plane) in designed.planes.iter_mut().enumerate() {
        plane.locations = Some(choice.chosen[i].iter().map(|c| c.location).collect());
        plane.touches = Some(choice.chosen[i].len() as u32);
    }
    designed.planes.retain(|p| p.touches != Some(0));
    if opts.without_references {
        designed.references.clear();
    }
    designed.references.retain(|r| r.planes.iter().all(|n| designed.planes.iter().any(|p| &p.name == n)));
    designed.name = format!("{}-designed", plan.name);
    designed.design = Some(crate::agent::plan::DesignNote {
        criterion: kept.name().to_string(),
        predicted_plates_rms_mm: round_to(choice.predicted[0].rms_mm, 4),
        predicted_box_rms_mm: choice.predicted.get(1).map(|b| round_to(b.rms_mm, 4)),
        prior_length_mm: round_to(opts.prior.length_mm, 4),
        prior_angle_rad: round_to(opts.prior.angle_rad, 6),
        noise_mm: round_to(opts.noise_mm, 5),
    });
    designed.validate("the designed plan").map_err(|e| DesignError::Other(e.to_string()))?;
    Ok(Design { plan: designed, kept, choices, random_predicted, candidates: cands.iter().map(Vec::len).collect(), noise_mm: opts.noise_mm, prior: opts.prior, prior_source: opts.prior_source.clone(), margin_deg: opts.margin_deg })
}

/// The precision points a controller has taught, from a TOML file's
/// `[controller.precision_points]` table (a `puma-mock` scenario's, or the
/// same table written from the controller's listing): name → joints, degrees.
pub fn taught_points(path: &std::path::Path) -> Result<std::collections::BTreeMap<String, [f64; 6]>, DesignError> {
    let shown = path.display();
    let text = std::fs::read_to_string(path).map_err(|e| DesignError::Other(format!("cannot read {shown}: {e}")))?;
    let doc: toml::Table = toml::from_str(&text).map_err(|e| DesignError::Other(format!("{shown}: {e}")))?;
    let Some(table) = doc.get("controller").and_then(|c| c.get("precision_points")).and_then(|t| t.as_table()) else {
        return Err(DesignError::Other(format!("{shown} has no [controller.precision_points] table")));
    };
    let mut out = std::collections::BTreeMap::new();
    for (name, v) in table {
        let joints: Option<Vec<f64>> = v.as_array().map(|a| a.iter().map(|x| x.as_float().or_else(|| x.as_integer().map(|i| i as f64))).collect::<Option<Vec<f64>>>()).unwrap_or(None);
        match joints.as_deref() {
            Some(&[a, b, c, d, e, f]) if [a, b, c, d, e, f].iter().all(|x| x.is_finite()) => {
                out.insert(name.clone(), [a, b, c, d, e, f]);
            }
            _ => return Err(DesignError::Other(format!("{shown}: field `controller.precision_points.{name}`: must be six joint angles in degrees"))),
        }
    }
    Ok(out)
}

/// The order a plate's chosen touches are made in: the calibration part (the
/// first chosen) by increasing roll, then the held-out part by decreasing
/// roll. From one touch to the next the arm moves in a straight line
/// (`MOVES`), whose orientation VAL interpolates the short way round: a roll
/// change of more than 180° would turn the wrist the other way, past its
/// limits (a design in choice order lost 30 of 220 touches to *Joint limit*
/// on the approach). The split is the identifier's, so which touches calibrate
/// is what the design chose.
fn touch_order(chosen: &[Candidate], fraction: f64) -> Vec<Candidate> {
    let held = ((chosen.len() as f64) * fraction.clamp(0.0, 0.9)).floor() as usize;
    let (cal, test) = chosen.split_at(chosen.len() - held);
    let (mut cal, mut test) = (cal.to_vec(), test.to_vec());
    cal.sort_by(|a, b| a.location[5].total_cmp(&b.location[5]));
    test.sort_by(|a, b| b.location[5].total_cmp(&a.location[5]));
    cal.extend(test);
    cal
}

/// `v` to `digits` decimals, as the plan states its prediction.
fn round_to(v: f64, digits: i32) -> f64 {
    let f = 10f64.powi(digits);
    (v * f).round() / f
}

/// Locations are written to a micrometre and a millidegree, as VAL prints
/// them (the design's figures do not move at that level).
fn round_location(loc: [f64; 6]) -> [f64; 6] {
    loc.map(|v| (v * 1000.0).round() / 1000.0)
}

/// The designed plan as TOML, headed by what it expects.
pub fn to_toml(design: &Design, command: &str, seconds: f64) -> Result<String, DesignError> {
    let body = toml::to_string(&design.plan).map_err(|e| DesignError::Other(format!("cannot write the plan: {e}")))?;
    let mut head = String::new();
    head.push_str(&format!("# Designed by `{command}` in {seconds:.1} s.\n"));
    head.push_str(&format!(
        "# Touch locations chosen by the {} criterion on the identification Jacobian of the plane-fit model\n# (23 parameters, prior widths {:.3} mm / {:.4} rad, touch noise {:.4} mm: {}); the held-out last {:.0} %\n# of each plate are the last chosen; each part in the order of its roll. Every touch's probe cycle, in\n# that order, stays {}° inside the joint limits.\n",
        design.kept.name(),
        design.prior.length_mm,
        design.prior.angle_rad,
        design.noise_mm,
        design.prior_source,
        100.0 * design.plan.holdout_fraction,
        design.margin_deg,
    ));
    head.push_str("# Predicted rigid-aligned RMS 3-D error after calibration (identify::predict), mm:\n");
    let fig = |p: &[PredictedAccuracy]| p.iter().map(|a| format!("{} {:.3}", a.name, a.rms_mm)).collect::<Vec<_>>().join(", ");
    for c in &design.choices {
        head.push_str(&format!("#   {:<10} {}   touches a plate {:?}{}\n", c.criterion.name(), fig(&c.predicted), c.per_plate, if c.criterion == design.kept { "   <- kept" } else { "" }));
    }
    head.push_str(&format!("#   random     {}   (the source plan's draws)\n", fig(&design.random_predicted)));
    let kept = design.kept_choice();
    head.push_str(&format!("# predicted_plates_rms_mm = {:.4}\n", kept.predicted[0].rms_mm));
    if let Some(b) = kept.predicted.get(1) {
        head.push_str(&format!("# predicted_box_rms_mm = {:.4}\n", b.rms_mm));
    }
    Ok(format!("{head}\n{body}"))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn realistic() -> Plan {
        Plan::load(std::path::Path::new(&format!("{}/scripts/plans/realistic-step-plate.toml", env!("CARGO_MANIFEST_DIR")))).unwrap()
    }

    fn taught() -> std::collections::BTreeMap<String, [f64; 6]> {
        taught_points(std::path::Path::new(&format!("{}/mocks/scenarios/realistic.toml", env!("CARGO_MANIFEST_DIR")))).unwrap()
    }

    /// The greedy step's `tr(W P)` is `identify::predict`'s mean square for the
    /// same covariance: the projection written out here is predict's.
    #[test]
    fn the_greedy_weight_is_predicts_mean_square() {
        let plan = realistic();
        let opts = DesignOptions { candidates_per_plate: 40, points: taught(), ..DesignOptions::new(60, 3) };
        let model = Model::new(&plan, &opts);
        let cands = candidates(&plan, &opts).unwrap();
        let touches: Vec<(usize, Joints)> = cands.iter().flatten().take(50).map(|c| (c.plane, c.joints)).collect();
        let volume: Vec<Joints> = plate_volume(&plan, 3, &opts.points).into_iter().take(60).collect();
        let p = model.covariance(&touches);
        let w = rigid_weight(&model, &volume);
        let n = model.set.len();
        let ms = (w.view((0, 0), (n, n)) * &p).trace();
        let rms = predict("plates", &model.robot, &model.set, &p, &volume, 1).unwrap().rms_mm;
        assert!((ms.sqrt() - rms).abs() < 1e-6 * rms, "{} vs {rms}", ms.sqrt());
    }

    /// The touch row is the derivative of the plate-normal tip coordinate:
    /// central differences of the nominal FK in each parameter.
    #[test]
    fn the_touch_row_is_the_finite_difference_of_the_normal_coordinate() {
        let plan = realistic();
        let opts = DesignOptions { candidates_per_plate: 5, points: taught(), ..DesignOptions::new(60, 5) };
        let model = Model::new(&plan, &opts);
        for c in candidates(&plan, &opts).unwrap().iter().flatten() {
            let r = model.row(c.plane, &c.joints);
            let n = plan.planes[c.plane].unit_normal();
            for (k, id) in model.set.iter().enumerate() {
                let h = 1e-6;
                let (mut plus, mut minus) = (model.robot.clone(), model.robot.clone());
                assert!(plus.add_to_param(id, h) && minus.add_to_param(id, -h));
                let fd = n.dot(&(plus.fk(&c.joints).translation.vector - minus.fk(&c.joints).translation.vector)) / (2.0 * h);
                assert!((fd - r[k]).abs() < 1e-6 * (1.0 + fd.abs()), "{id}: {} vs {fd}", r[k]);
            }
        }
    }

    /// The configurations the realistic scenario's clear points teach: LEFT
    /// for the y plate, RIGHT for the others.
    #[test]
    fn the_plate_configuration_is_the_taught_one() {
        let plan = realistic();
        let robot = nominal_robot(&plan);
        for plane in &plan.planes {
            let (c, _) = plate_configuration(&plan, plane, &robot, &narrowed(5.0), &taught()).unwrap();
            let left = c.arm == crate::kinematics::inverse::Arm::Left;
            assert_eq!(left, plane.name == "y", "plate {}: {c}", plane.name);
        }
    }
}
