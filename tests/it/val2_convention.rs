//! The VAL II conventions of `probecal::kinematics::val2` (joints are the D-H
//! angles, world frame = D-H frame 0, `R = Rz(O − 90°)·Ry(A + 90°)·Rz(T)`) checked
//! against what real controllers printed, not against the project's own code:
//! the six locations the thesis's PUMA recorded both ways (Appendix 5,
//! `tests/data/appendix5-six-pairs.lst`, transcribed from the printed listing)
//! and the V+ `WHERE` of `../shared/reference/val2.md`. The mock, the host and
//! the golden transcripts all share `Location::to_pose`/`from_pose` and the link
//! table; a convention error there would agree with itself everywhere else.

use nalgebra::{Rotation3, UnitQuaternion, Vector3};
use probecal::kinematics::listing::{Pair, check, fit_tool_translation};
use probecal::kinematics::presets::puma560_probe;
use probecal::kinematics::{JointsDeg, Listing, Location};

/// The thesis's real listing, relative to the package root.
pub const APPENDIX5: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/data/appendix5-six-pairs.lst");

fn appendix5_pairs() -> Vec<Pair> {
    let listing = Listing::parse(&std::fs::read_to_string(APPENDIX5).unwrap()).unwrap();
    let pairing = listing.pairs();
    assert!(pairing.unpaired.is_empty(), "{:?}", pairing.unpaired);
    pairing.pairs
}

/// The controller's TOOL translation the real listing implies, from the fit
/// below: (4.943, −0.050, 302.173) ± 0.016 mm (1σ), rounded. It is not Table
/// 5.1's (5, 0, 302.34): the reference page warns that the controller's TOOL
/// need not equal the calibrated one.
pub const APPENDIX5_TOOL_MM: [f64; 3] = [4.95, -0.03, 302.2];
/// How far the fitted TOOL may be from [`APPENDIX5_TOOL_MM`]: 3σ of the fit.
pub const APPENDIX5_TOOL_TOL_MM: f64 = 0.05;
/// Per pair, after the fit: the nominal model reproduces a real PUMA's listing to
/// about 0.05 mm and 0.01° (reference page; here 0.063 mm and 0.010° RMS, at most
/// 0.107 mm and 0.014°). The bounds leave 10 % over the worst pair for a change of
/// summation order, and are far below what a convention error gives (degrees and
/// millimetres: see `spoilt_conventions_miss_the_real_listing`).
pub const APPENDIX5_MAX_MM: f64 = 0.12;
pub const APPENDIX5_MAX_DEG: f64 = 0.02;

/// Thesis Appendix 5's PUMA, checked by the library functions `check-listing
/// --fit-tool` runs: with the TOOL translation fitted, the nominal probe model
/// (Table 5.1, θi = Ji, world = frame 0) gives each recorded X Y Z O A T from
/// its joints to ≤ 0.12 mm and ≤ 0.02°. The orientation check is what the
/// O A T convention answers for: the fit uses positions only.
#[test]
fn appendix5_listing_is_reproduced_with_a_fitted_tool() {
    let pairs = appendix5_pairs();
    assert_eq!(pairs.len(), 6);
    let model = puma560_probe();
    let fit = fit_tool_translation(&model, &pairs).unwrap();
    for i in 0..3 {
        let t = fit.translation_mm[i];
        assert!((t - APPENDIX5_TOOL_MM[i]).abs() < APPENDIX5_TOOL_TOL_MM, "TOOL component {i}: {t} (fit {fit:?})");
        // Six pairs whose residuals are a few hundredths of a mm: σ ≈ 0.04/√6.
        assert!(fit.std_mm[i] > 0.005 && fit.std_mm[i] < 0.05, "{fit:?}");
    }
    let c = check(&model.with_tool(fit.tool()), &pairs);
    for d in &c.per_pair {
        assert!(d.position_mm <= APPENDIX5_MAX_MM, "{}: {} mm off ({:?})", d.name, d.position_mm, d.dp_mm);
        assert!(d.orientation_deg <= APPENDIX5_MAX_DEG, "{}: {}° off", d.name, d.orientation_deg);
    }
    assert!(c.position_rms_mm < 0.08 && c.orientation_rms_deg < 0.013, "{c:?}");
}

/// The rotation the reference page gives for X Y Z O A T, built with nalgebra
/// alone (not `Location::to_pose`): Rz(O − 90°)·Ry(A + 90°)·Rz(T).
pub(crate) fn val2_rotation(o: f64, a: f64, t: f64) -> UnitQuaternion<f64> {
    zyz(o - 90.0, a + 90.0, t)
}

/// A plain Z-Y-Z Euler rotation Rz(z1)·Ry(y)·Rz(z2), degrees.
fn zyz(z1: f64, y: f64, z2: f64) -> UnitQuaternion<f64> {
    let rz = |d: f64| Rotation3::from_axis_angle(&Vector3::z_axis(), d.to_radians());
    let ry = |d: f64| Rotation3::from_axis_angle(&Vector3::y_axis(), d.to_radians());
    UnitQuaternion::from_rotation_matrix(&(rz(z1) * ry(y) * rz(z2)))
}

/// The same real listing, its orientations built from the reference page's
/// formula independently of `Location::to_pose`: the two agree with each other
/// to rounding, and with the model's rotation for the joints to ≤ 0.02°, so
/// `to_pose` is the reference page's convention and that convention is the real
/// controller's.
#[test]
fn appendix5_orientations_follow_the_reference_formula() {
    let model = puma560_probe();
    for p in appendix5_pairs() {
        let l = p.location;
        let reference = val2_rotation(l.o, l.a, l.t);
        assert!(reference.angle_to(&l.to_pose().rotation) < 1e-12, "{}: to_pose is not the reference formula", p.name);
        let gap = reference.angle_to(&model.fk(&p.joints.to_rad()).rotation).to_degrees();
        assert!(gap <= APPENDIX5_MAX_DEG, "{}: {gap}° between the listed O A T and the model's rotation", p.name);
    }
}

/// The shipped convention, spoilt in the ways a sign or offset slip would spoil
/// it, misses the real listing by far more than the bounds above: so the checks
/// above can fail. (−O, −T, O − 90° where O + 90° was meant, and V+'s plain
/// Z-Y-Z read as O A T.) Each misses its worst pair by 76° or more; the
/// assertion asks for 15 times the bound.
#[test]
fn spoilt_conventions_miss_the_real_listing() {
    let model = puma560_probe();
    let spoilt: [(&str, fn(&Location) -> UnitQuaternion<f64>); 4] = [
        ("O negated", |l| val2_rotation(-l.o, l.a, l.t)),
        ("T negated", |l| val2_rotation(l.o, l.a, -l.t)),
        ("O offset the other way", |l| zyz(l.o + 90.0, l.a + 90.0, l.t)),
        ("plain Z-Y-Z", |l| zyz(l.o, l.a, l.t)),
    ];
    for (what, rotation) in spoilt {
        let worst = appendix5_pairs()
            .iter()
            .map(|p| rotation(&p.location).angle_to(&model.fk(&p.joints.to_rad()).rotation).to_degrees())
            .fold(0.0, f64::max);
        assert!(worst > 15.0 * APPENDIX5_MAX_DEG, "{what}: worst pair only {worst}° off");
    }
}

/// The V+ `WHERE` of the reference page: joints (0, −74.145, 143.465, 53.879,
/// 54.867, −0.005) and angles (42.991, 104.348, 51.261) under V+'s `y p r`
/// header. They are V+'s yaw, pitch, roll, a plain Z-Y-Z Rz(y)·Ry(p)·Rz(r): that
/// rotation is the model's for the joints to the print resolution (0.001°
/// joints: a few thousandths of a degree). Read as VAL II's O A T they name
/// another rotation, 120° away; VAL II would print (y + 90°, p − 90°, r) =
/// (132.991, 14.348, 51.261). The rotation of the chain depends on the joints
/// and the twists α only, so the V+ arm's lengths and TOOL (not known: its
/// X Y Z are not checked) do not enter.
#[test]
fn vplus_where_angles_are_yaw_pitch_roll() {
    let joints = JointsDeg([0.0, -74.145, 143.465, 53.879, 54.867, -0.005]);
    let (yaw, pitch, roll) = (42.991, 104.348, 51.261);
    let model = puma560_probe().fk(&joints.to_rad()).rotation;
    let as_zyz = zyz(yaw, pitch, roll).angle_to(&model).to_degrees();
    assert!(as_zyz < 0.003, "y p r as plain Z-Y-Z: {as_zyz}° from the model");
    let as_oat = val2_rotation(yaw, pitch, roll).angle_to(&model).to_degrees();
    assert!((as_oat - 120.0).abs() < 0.1, "y p r read as O A T: {as_oat}° from the model");
    // What VAL II prints for that posture.
    let printed = Location::from_pose(&puma560_probe().fk(&joints.to_rad())).rounded();
    assert!((printed.o - (yaw + 90.0)).abs() < 0.002 && (printed.a - (pitch - 90.0)).abs() < 0.002 && (printed.t - roll).abs() < 0.002, "{printed:?}");
}
