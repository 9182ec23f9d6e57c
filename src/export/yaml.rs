//! The calibrated parameters as YAML, after ROS `robot_calibration`'s
//! `calibration_<date>.yaml` (one `name: offset` line per calibrated parameter,
//! and `urdf:` naming the calibrated URDF beside it). Every number's unit is
//! in its key: the identified errors Δρ by name, lengths under `errors_mm` and
//! angles under `errors_rad`, in the order of the parameter vector; then the
//! calibrated chain itself, `ρ⁰ + Δρ`, link by link (Eq. 3.36's a, d, α, the
//! joint offset Δθ and β), with D-H frame 0 in the world and the TOOL.

use super::urdf::xyz_rpy;
use crate::kinematics::{Link, ParamVector, Robot};
use serde::Serialize;
use serde_yaml_ng::{Mapping, Value};

/// The document's layout version: a reader checks it before the keys below.
pub const SCHEMA_VERSION: u32 = 1;

/// The YAML document.
#[derive(Debug, Clone, Serialize)]
pub struct ParamsDocument {
    pub schema_version: u32,
    /// `probecal <version>`.
    pub generator: String,
    /// The nominal model the errors apply to (a thesis table).
    pub model: String,
    /// The identification's JSON the errors were read from.
    pub params: Option<String>,
    /// The calibrated URDF written with this file, as `robot_calibration` names it.
    pub urdf: Option<String>,
    /// Identified length errors (mm).
    pub errors_mm: Mapping,
    /// Identified angle errors (rad).
    pub errors_rad: Mapping,
    /// The calibrated chain.
    pub calibrated: Chain,
}

/// The calibrated chain `A0 · BOFF · A1 … A6 · TOOL` in its parameters.
#[derive(Debug, Clone, Serialize)]
pub struct Chain {
    /// D-H frame 0 in the world frame (`A0 · BOFF`): xyz in mm, fixed-axis
    /// roll, pitch, yaw in rad (the URDF's `world_to_base` origin).
    pub frame0: Origin,
    /// The base link 0 of Table 4.4 when the model has one.
    pub base_link: Option<LinkParams>,
    pub links: Vec<LinkParams>,
    pub tool: ToolParams,
}

#[derive(Debug, Clone, Serialize)]
pub struct Origin {
    pub xyz_mm: [f64; 3],
    pub rpy_rad: [f64; 3],
}

#[derive(Debug, Clone, Serialize)]
pub struct LinkParams {
    pub link: u8,
    pub a_mm: f64,
    pub d_mm: f64,
    pub alpha_rad: f64,
    /// Added to the joint reading to give the D-H angle θ (the identified Δθ).
    pub theta_offset_rad: f64,
    pub beta_rad: f64,
}

/// The TOOL transform `Trans(x, y, z) · Rot(z, yaw) · Rot(y, pitch) · Rot(x, roll)` in frame-6 axes.
#[derive(Debug, Clone, Serialize)]
pub struct ToolParams {
    pub x_mm: f64,
    pub y_mm: f64,
    pub z_mm: f64,
    pub roll_rad: f64,
    pub pitch_rad: f64,
    pub yaw_rad: f64,
}

fn link_params(link: u8, l: &Link) -> LinkParams {
    LinkParams { link, a_mm: l.a, d_mm: l.d, alpha_rad: l.alpha, theta_offset_rad: l.theta_offset, beta_rad: l.beta }
}

impl ParamsDocument {
    /// The document for `calibrated` (the nominal `model` plus `errors`).
    pub fn new(model: &str, errors: &ParamVector, calibrated: &Robot) -> Self {
        let mut errors_mm = Mapping::new();
        let mut errors_rad = Mapping::new();
        for (id, v) in errors.iter() {
            let map = if id.is_length() { &mut errors_mm } else { &mut errors_rad };
            map.insert(Value::from(id.to_string()), Value::from(v));
        }
        let (xyz, rpy_rad) = xyz_rpy(&calibrated.frame0());
        let t = &calibrated.tool;
        ParamsDocument {
            schema_version: SCHEMA_VERSION,
            generator: format!("probecal {}", env!("CARGO_PKG_VERSION")),
            model: model.to_string(),
            params: None,
            urdf: None,
            errors_mm,
            errors_rad,
            calibrated: Chain {
                frame0: Origin { xyz_mm: xyz.map(|v| v * 1000.0), rpy_rad },
                base_link: calibrated.link0.as_ref().map(|l| link_params(0, l)),
                links: calibrated.links.iter().enumerate().map(|(i, l)| link_params(i as u8 + 1, l)).collect(),
                tool: ToolParams { x_mm: t.x, y_mm: t.y, z_mm: t.z, roll_rad: t.roll, pitch_rad: t.pitch, yaw_rad: t.yaw },
            },
        }
    }

    /// The YAML text, after a comment saying what it is.
    pub fn to_yaml(&self) -> String {
        let body = serde_yaml_ng::to_string(self).expect("the document is plain maps, lists and numbers");
        format!(
            "# The PUMA 560 calibrated by probecal: identified errors (calibrated = nominal + error)\n\
             # and the calibrated chain A0 BOFF A1..A6 TOOL (thesis Eq. 3.36, 4.46-4.47). Units are in the keys.\n{body}"
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kinematics::presets::puma560_probe;
    use crate::kinematics::{ParamSet, ParamVector};

    /// The errors read back from the YAML as written, in their order and
    /// split by unit; the calibrated a2 is Table 5.1's 431.8 mm plus its error.
    #[test]
    fn errors_and_chain_read_back() {
        let errors = ParamVector::new(ParamSet::parse_list("a2,theta3,beta2,d4").unwrap(), vec![0.25, -1.5e-4, 3e-5, -0.125]);
        let robot = puma560_probe().perturbed(&errors).unwrap();
        let text = ParamsDocument::new("probe", &errors, &robot).to_yaml();
        let back: serde_yaml_ng::Value = serde_yaml_ng::from_str(&text).unwrap();
        let keys = |m: &str| back[m].as_mapping().unwrap().iter().map(|(k, v)| (k.as_str().unwrap().to_string(), v.as_f64().unwrap())).collect::<Vec<_>>();
        assert_eq!(keys("errors_mm"), [("a2".to_string(), 0.25), ("d4".to_string(), -0.125)]);
        assert_eq!(keys("errors_rad"), [("theta3".to_string(), -1.5e-4), ("beta2".to_string(), 3e-5)]);
        assert_eq!(back["calibrated"]["links"][1]["a_mm"].as_f64(), Some(431.8 + 0.25));
        assert_eq!(back["calibrated"]["tool"]["z_mm"].as_f64(), Some(302.34));
        assert!(back["calibrated"]["base_link"].is_null());
        assert_eq!(back["schema_version"].as_u64(), Some(u64::from(SCHEMA_VERSION)));
    }
}
