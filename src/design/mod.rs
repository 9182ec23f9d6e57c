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

pub mod candidates;
pub mod cycle;
pub mod information;
pub mod options;
pub mod output;

pub use candidates::{candidates, narrowed, nominal_robot, plate_configuration, tilt_deg};
use information::{greedy, rigid_weight};
pub use information::{Model, calibration_part, plate_volume, predicted};
pub use options::{Candidate, Criterion, DEFAULT_NOISE_MM, DesignError, DesignOptions, THESIS_SOURCE, THESIS_WIDTHS, pilot_widths};
use output::{round_location, round_to, touch_order};
pub use output::{Choice, Design, to_toml};
use crate::agent::locations::random_location;
use crate::agent::plan::Plan;
use crate::kinematics::inverse::{JointLimits, inverse_nearest};
use crate::kinematics::val2::Location;
use crate::kinematics::Joints;
pub use cycle::{CycleCheck, PERCEIVED_OFFSET_MM};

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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::identify::predict::predict;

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
