//! `probecal export`: the calibrated PUMA 560 as a URDF and its parameters as
//! YAML. The URDF is read back with `urdf-rs` (an independent URDF reader) and
//! its forward kinematics are composed here from the parsed joint origins —
//! `xyz`, fixed-axis `rpy`, the revolute joints' axes — with plain matrices, not
//! probecal's chain code; at random joints they must put the tool where
//! probecal's calibrated model does, to 1e-6 mm and 1e-9 rad (the file keeps
//! every digit of f64, so only rounding of the composition remains, ~1e-12 mm).

use nalgebra::{Matrix3, Matrix4, Vector3};
use probecal::kinematics::presets::{puma560_modified_with_base, puma560_probe};
use probecal::kinematics::{ParamSet, ParamVector, Robot};
use rand::{Rng, SeedableRng};
use std::collections::BTreeMap;
use std::path::Path;
use std::process::{Command, Output};

/// A parameter file as `identify --json` writes it: `{"errors": {name: value}}`.
fn write_params(path: &Path, errors: &ParamVector) {
    let map: BTreeMap<String, f64> = errors.iter().map(|(id, v)| (id.to_string(), v)).collect();
    std::fs::write(path, serde_json::to_string(&serde_json::json!({ "errors": map })).unwrap()).unwrap();
}

fn export(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_probecal")).arg("export").args(args).output().unwrap()
}

/// `Rz(yaw) · Ry(pitch) · Rx(roll)`, URDF's fixed-axis roll-pitch-yaw, written out.
fn rpy_matrix([r, p, y]: [f64; 3]) -> Matrix3<f64> {
    let rx = Matrix3::new(1.0, 0.0, 0.0, 0.0, r.cos(), -r.sin(), 0.0, r.sin(), r.cos());
    let ry = Matrix3::new(p.cos(), 0.0, p.sin(), 0.0, 1.0, 0.0, -p.sin(), 0.0, p.cos());
    let rz = Matrix3::new(y.cos(), -y.sin(), 0.0, y.sin(), y.cos(), 0.0, 0.0, 0.0, 1.0);
    rz * ry * rx
}

/// Rotation by `angle` about the unit `axis` (Rodrigues).
fn axis_angle(axis: Vector3<f64>, angle: f64) -> Matrix3<f64> {
    let k = axis.normalize();
    let kx = Matrix3::new(0.0, -k.z, k.y, k.z, 0.0, -k.x, -k.y, k.x, 0.0);
    Matrix3::identity() + kx * angle.sin() + kx * kx * (1.0 - angle.cos())
}

fn homogeneous(r: Matrix3<f64>, p: Vector3<f64>) -> Matrix4<f64> {
    let mut m = Matrix4::identity();
    m.fixed_view_mut::<3, 3>(0, 0).copy_from(&r);
    m.fixed_view_mut::<3, 1>(0, 3).copy_from(&p);
    m
}

/// One joint as the URDF describes it.
struct UrdfJoint {
    /// Its origin in the parent link's frame, mm.
    origin: Matrix4<f64>,
    /// The axis of a revolute joint; `None` for a fixed one.
    axis: Option<Vector3<f64>>,
    /// `<limit lower upper>` (rad).
    limits: (f64, f64),
}

/// The chain from `world` to `tool0` as the URDF describes it.
fn urdf_chain(robot: &urdf_rs::Robot) -> Vec<UrdfJoint> {
    let mut chain = Vec::new();
    let mut link = "world".to_string();
    while link != "tool0" {
        let joint = robot.joints.iter().find(|j| j.parent.link == link).unwrap_or_else(|| panic!("no joint leaves link {link}"));
        let xyz = Vector3::from(*joint.origin.xyz) * 1000.0;
        let origin = homogeneous(rpy_matrix(*joint.origin.rpy), xyz);
        let axis = match joint.joint_type {
            urdf_rs::JointType::Revolute => Some(Vector3::from(*joint.axis.xyz)),
            urdf_rs::JointType::Fixed => None,
            ref other => panic!("joint {} is {other:?}", joint.name),
        };
        chain.push(UrdfJoint { origin, axis, limits: (joint.limit.lower, joint.limit.upper) });
        link = joint.child.link.clone();
    }
    chain
}

fn fk(chain: &[UrdfJoint], q: &[f64; 6]) -> Matrix4<f64> {
    let mut t = Matrix4::identity();
    let mut joints = q.iter();
    for j in chain {
        t *= j.origin;
        if let Some(axis) = &j.axis {
            t *= homogeneous(axis_angle(*axis, *joints.next().expect("six revolute joints")), Vector3::zeros());
        }
    }
    t
}

/// Parses the URDF at `urdf` with urdf-rs and checks its kinematics against
/// `calibrated` at 200 random joint vectors within the URDF's limits: to
/// 1e-6 mm in position and 1e-9 in the rotation matrix (the export writes
/// 17 significant digits; these are rounding bounds, far below any error).
pub(crate) fn urdf_reproduces(urdf: &Path, calibrated: &Robot, seed: u64) {
    let parsed = urdf_rs::read_file(&urdf).expect("urdf-rs parses the export");
    assert_eq!(parsed.links.len(), 10);
    let chain = urdf_chain(&parsed);
    let limits: Vec<(f64, f64)> = chain.iter().filter(|j| j.axis.is_some()).map(|j| j.limits).collect();
    assert_eq!(limits.len(), 6);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    for _ in 0..200 {
        let q: [f64; 6] = std::array::from_fn(|i| rng.random_range(limits[i].0..=limits[i].1));
        let t = fk(&chain, &q);
        let want = calibrated.fk(&q);
        let dp = (t.fixed_view::<3, 1>(0, 3) - want.translation.vector).norm();
        let r: Matrix3<f64> = t.fixed_view::<3, 3>(0, 0).into();
        let dr = (r - want.rotation.to_rotation_matrix().into_inner()).abs().max();
        assert!(dp < 1e-6 && dr < 1e-9, "{} at {q:?}: {dp} mm, {dr} off in the rotation matrix", urdf.display());
    }
}

/// Exports `errors` on `model`, parses the URDF and checks its kinematics
/// against `calibrated` at 200 random joint vectors within the URDF's limits.
fn round_trip(model: &str, errors: &ParamVector, calibrated: &Robot, seed: u64) {
    let dir = tempfile::tempdir().unwrap();
    let params = dir.path().join("params.json");
    write_params(&params, errors);
    let (urdf, yaml) = (dir.path().join("calibrated.urdf"), dir.path().join("calibration.yaml"));
    let o = export(&["--model", model, "--params", params.to_str().unwrap(), "--urdf", urdf.to_str().unwrap(), "--yaml", yaml.to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    urdf_reproduces(&urdf, calibrated, seed);
    // The YAML says the same errors as the parameter file (as serde_json reads
    // it, which may differ from the value written by an ulp) and names the URDF
    // beside it.
    let doc: serde_yaml_ng::Value = serde_yaml_ng::from_str(&std::fs::read_to_string(&yaml).unwrap()).unwrap();
    assert_eq!(doc["urdf"].as_str(), Some("calibrated.urdf"));
    let json: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&params).unwrap()).unwrap();
    for id in errors.set.iter() {
        let unit = if id.is_length() { "errors_mm" } else { "errors_rad" };
        let name = id.to_string();
        assert_eq!(doc[unit][name.as_str()].as_f64(), json["errors"][&name].as_f64(), "{id}");
    }
}

/// Table 5.1's probe model with errors on the 23 parameters of §5.5 and the
/// β and tool parameters besides, a few mm and mrad (Table 5.6's are ≤ 1 mm,
/// ≤ 0.2°, so these are larger than any real result).
#[test]
fn urdf_of_the_probe_model_reproduces_its_kinematics() {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
    let set = ParamSet::everything(1, true);
    let errors = ParamVector::uniform(set, 3.0, 0.01, &mut rng);
    let calibrated = puma560_probe().perturbed(&errors).unwrap();
    round_trip("probe", &errors, &calibrated, 12);
}

/// Table 4.4's model: the base link 0's errors and BOFF end up in
/// `world_to_base`.
#[test]
fn urdf_of_the_model_with_base_reproduces_its_kinematics() {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(21);
    let errors = ParamVector::uniform(ParamSet::everything(0, true), 3.0, 0.01, &mut rng);
    let calibrated = puma560_modified_with_base().perturbed(&errors).unwrap();
    round_trip("modified-base", &errors, &calibrated, 22);
}

/// Errors of the base link on a model without one: exit 2, naming them.
#[test]
fn base_errors_on_the_probe_model_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let params = dir.path().join("params.json");
    write_params(&params, &ParamVector::new(ParamSet::parse_list("a2,d0").unwrap(), vec![0.1, 0.2]));
    let urdf = dir.path().join("out.urdf");
    let o = export(&["--params", params.to_str().unwrap(), "--urdf", urdf.to_str().unwrap()]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("link-0 parameters (d0)") && !urdf.exists(), "{err}");
}
