//! Where each touch goes: the locations seam. A provider gives touch `index`
//! of a plane, on its `attempt`-th try, a location X Y Z O A T (mm, degrees)
//! on the plate as the plan declares it; the probe cycle then moves it with
//! the plate as the arm perceives it and lifts it out of the approach
//! clearance ([`place`]), so no provider can put the approach inside it.
//!
//! Thesis §5.4 (footnote 5): the location above the plane "can be done either
//! on-line using VAL II random generator, given the intervals of Cartesian
//! coordinates, or through off-line planning". The first is
//! [`RandomLocations`] (Appendix 5's `random`); the second is a designed list,
//! [`Listed`], or the plan's own `locations` ([`FromPlan`], the collection's
//! default: the list where a plane has one, the random draw elsewhere).

use super::plan::{Plan, PlanePlan};
use nalgebra::Vector3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Gives each touch its location.
pub trait Locations {
    /// The location of touch `index` (of the whole plan) on plane
    /// `plane_index`, for its `attempt`-th try (0 first), on the plate as the
    /// plan declares it. `None`: there is no location for this try, and the
    /// touch is given up.
    fn location(&self, plan: &Plan, plane_index: usize, index: u64, attempt: u32) -> Option<[f64; 6]>;
}

/// Appendix 5's `random`: the plane's start plus offsets drawn uniformly from
/// the plan's ranges, a new draw for every try.
///
/// Each touch index draws from its own ChaCha stream of the plan's seed, so a
/// resumed collection touches exactly where an uninterrupted one would have.
#[derive(Debug, Clone, Copy, Default)]
pub struct RandomLocations;

impl Locations for RandomLocations {
    fn location(&self, plan: &Plan, plane_index: usize, index: u64, attempt: u32) -> Option<[f64; 6]> {
        Some(draw(plan, &plan.planes[plane_index], index, attempt))
    }
}

/// The plan's own choice, plane by plane: its listed `locations` (what
/// `probecal design` writes) on the first try and none on a retry, or where
/// a plane lists none, the random draw of [`RandomLocations`] — exactly it, so
/// a plan without lists touches bit for bit where it always did.
#[derive(Debug, Clone, Copy, Default)]
pub struct FromPlan;

impl Locations for FromPlan {
    fn location(&self, plan: &Plan, plane_index: usize, index: u64, attempt: u32) -> Option<[f64; 6]> {
        let plane = &plan.planes[plane_index];
        match &plane.locations {
            None => RandomLocations.location(plan, plane_index, index, attempt),
            Some(_) if attempt > 0 => None,
            Some(list) => list.get(usize::try_from(index.checked_sub(plan.first_index(plane_index))?).ok()?).copied(),
        }
    }
}

fn draw(plan: &Plan, plane: &PlanePlan, index: u64, attempt: u32) -> [f64; 6] {
    let mut rng = ChaCha8Rng::seed_from_u64(plan.seed);
    rng.set_stream(index);
    let ranges = plane.random.as_array();
    let mut draw = || -> [f64; 6] { std::array::from_fn(|k| if ranges[k][0] < ranges[k][1] { rng.random_range(ranges[k][0]..=ranges[k][1]) } else { ranges[k][0] }) };
    let mut offsets = draw();
    for _ in 0..attempt {
        offsets = draw();
    }
    std::array::from_fn(|k| plane.start[k] + offsets[k])
}

/// Where a touch goes on the plate as the arm perceives it, `offset_mm` along
/// the normal from where the plan declares it: the location moved with the
/// plate, then lifted along the normal if it would end inside the approach
/// clearance.
pub fn place(plan: &Plan, plane: &PlanePlan, offset_mm: f64, location: &[f64; 6]) -> [f64; 6] {
    let n = plane.unit_normal();
    let mut loc: [f64; 6] = std::array::from_fn(|k| location[k] + if k < 3 { n[k] * offset_mm } else { 0.0 });
    let lift = plan.motion.approach_clearance_mm - clearance_of(plan, plane, offset_mm, &loc);
    if lift > 0.0 {
        let q = Vector3::new(loc[0], loc[1], loc[2]) + n * lift;
        loc[0] = q.x;
        loc[1] = q.y;
        loc[2] = q.z;
    }
    loc
}

/// The random location of touch `index`, attempt `attempt`, on the plate
/// `offset_mm` along its normal from where the plan declares it: what the
/// collection touches by default, for the studies that predict it.
pub fn random_location(plan: &Plan, plane: &PlanePlan, offset_mm: f64, index: u64, attempt: u32) -> [f64; 6] {
    place(plan, plane, offset_mm, &draw(plan, plane, index, attempt))
}

/// The height of the ball above the plate's surface as the arm perceives it
/// (`offset_mm` along the normal from the declared point), mm.
pub fn clearance_of(plan: &Plan, plane: &PlanePlan, offset_mm: f64, loc: &[f64; 6]) -> f64 {
    plane.unit_normal().dot(&(Vector3::new(loc[0], loc[1], loc[2]) - Vector3::from(plane.point))) - offset_mm - plan.probe.ball_radius_mm
}

/// A designed list: every touch's location, plane by plane in touch order. A
/// touch has the one location the design gave it, so a retry has nowhere else
/// to go and the touch is given up.
#[derive(Debug, Clone, PartialEq)]
pub struct Listed {
    planes: Vec<Vec<[f64; 6]>>,
}

/// A list that does not fit its plan.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ListedError {
    #[error("the list has locations for {listed} planes, the plan {planes}")]
    Planes { listed: usize, planes: usize },
    #[error("plane {plane:?}: {listed} locations listed for its {touches} touches")]
    Touches { plane: String, listed: usize, touches: u32 },
    #[error("plane {plane:?}, location {k}: {value} is not a finite number")]
    NotFinite { plane: String, k: usize, value: f64 },
}

impl Listed {
    /// `planes[i][k]` is touch `k` of the plan's plane `i`; there must be one
    /// location for every touch.
    pub fn new(plan: &Plan, planes: Vec<Vec<[f64; 6]>>) -> Result<Self, ListedError> {
        if planes.len() != plan.planes.len() {
            return Err(ListedError::Planes { listed: planes.len(), planes: plan.planes.len() });
        }
        for (i, (listed, plane)) in planes.iter().zip(&plan.planes).enumerate() {
            let touches = plan.touches_on(i);
            if listed.len() != touches as usize {
                return Err(ListedError::Touches { plane: plane.name.clone(), listed: listed.len(), touches });
            }
            for (k, loc) in listed.iter().enumerate() {
                if let Some(value) = loc.iter().copied().find(|v| !v.is_finite()) {
                    return Err(ListedError::NotFinite { plane: plane.name.clone(), k, value });
                }
            }
        }
        Ok(Listed { planes })
    }
}

impl Locations for Listed {
    fn location(&self, plan: &Plan, plane_index: usize, index: u64, attempt: u32) -> Option<[f64; 6]> {
        let k = index.checked_sub(plan.first_index(plane_index))?;
        if attempt > 0 {
            return None;
        }
        self.planes.get(plane_index)?.get(usize::try_from(k).ok()?).copied()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::agent::fake::{PLATE_Z, plan};

    /// The approach point is lifted out of the clearance when the random z range
    /// would end it too close to the plate.
    #[test]
    fn approach_never_ends_inside_the_clearance() {
        let mut p = plan("thesis");
        p.planes[0].random.z = [-40.0, 0.0];
        for index in 0..200 {
            let loc = random_location(&p, &p.planes[0], 0.0, index, 0);
            assert!(loc[2] - (PLATE_Z + p.probe.ball_radius_mm) >= p.motion.approach_clearance_mm - 1e-9);
        }
    }

    /// Every index has its own stream: a resumed run draws what the original drew.
    #[test]
    fn random_locations_depend_only_on_seed_index_and_attempt() {
        let p = plan("thesis");
        let a = random_location(&p, &p.planes[0], 0.0, 17, 1);
        let b = random_location(&p, &p.planes[0], 0.0, 17, 1);
        assert_eq!(a, b);
        assert_ne!(a, random_location(&p, &p.planes[0], 0.0, 17, 0));
        assert_ne!(a, random_location(&p, &p.planes[0], 0.0, 16, 1));
    }

    /// The random provider, placed, is `random_location`: the collection and
    /// the studies that predict it touch the same places.
    #[test]
    fn the_random_provider_placed_is_random_location() {
        let p = plan("edge-search");
        for (index, attempt, offset) in [(0, 0, 0.0), (3, 2, 1.5), (4, 1, -2.0)] {
            let drawn = RandomLocations.location(&p, 0, index, attempt).unwrap();
            assert_eq!(place(&p, &p.planes[0], offset, &drawn), random_location(&p, &p.planes[0], offset, index, attempt));
        }
    }

    /// The plan's provider: a plane without a list is the random draw,
    /// attempt for attempt; a listed plane gives touch k its k-th location
    /// once.
    #[test]
    fn the_plans_provider_is_its_list_or_the_random_draw() {
        let mut p = plan("edge-search");
        for (index, attempt) in [(0, 0), (3, 2), (4, 1)] {
            assert_eq!(FromPlan.location(&p, 0, index, attempt), RandomLocations.location(&p, 0, index, attempt));
        }
        let listed: Vec<[f64; 6]> = (0..5).map(|k| [400.0 + 10.0 * f64::from(k), -20.0, -430.0, 0.0, 90.0, 0.0]).collect();
        p.planes[0].locations = Some(listed.clone());
        for (k, loc) in listed.iter().enumerate() {
            assert_eq!(FromPlan.location(&p, 0, k as u64, 0), Some(*loc));
            assert_eq!(FromPlan.location(&p, 0, k as u64, 1), None);
        }
        assert_eq!(FromPlan.location(&p, 0, 5, 0), None);
    }

    /// A list gives each touch its own location on the first try and none on
    /// a retry, and one that does not fit the plan is refused naming the plane.
    #[test]
    fn a_listed_plan_gives_each_touch_its_location_once() {
        let p = plan("edge-search");
        let listed: Vec<[f64; 6]> = (0..5).map(|k| [400.0 + 10.0 * f64::from(k), -20.0, -430.0, 0.0, 90.0, 0.0]).collect();
        let l = Listed::new(&p, vec![listed.clone()]).unwrap();
        for (k, loc) in listed.iter().enumerate() {
            assert_eq!(l.location(&p, 0, k as u64, 0), Some(*loc));
            assert_eq!(l.location(&p, 0, k as u64, 1), None);
        }
        assert_eq!(l.location(&p, 0, 5, 0), None, "past the plane's touches");
        let short = Listed::new(&p, vec![listed[..4].to_vec()]).unwrap_err();
        assert_eq!(short, ListedError::Touches { plane: "z".into(), listed: 4, touches: 5 });
        assert!(short.to_string().contains("plane \"z\""), "{short}");
        let mut bad = listed.clone();
        bad[2][1] = f64::NAN;
        assert!(matches!(Listed::new(&p, vec![bad]), Err(ListedError::NotFinite { k: 2, .. })));
        assert!(matches!(Listed::new(&p, vec![]), Err(ListedError::Planes { listed: 0, planes: 1 })));
    }
}
