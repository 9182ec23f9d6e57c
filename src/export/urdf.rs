//! The calibrated chain as a URDF document (the ROS robot description format:
//! `<robot>` of `<link>`s and `<joint>`s, each joint with an `<origin xyz rpy>`
//! in its parent link's frame, metres and radians). The chain and its frames
//! are [`super::joint_origins`]'s; this module only writes them.
//!
//! The revolute joints carry the PUMA 560's joint ranges as `<limit>`. URDF
//! requires `effort` and `velocity` there too; a calibration knows neither, so
//! they are written as 0 with a comment saying so, to be set from the arm's data
//! sheet before the file is used for motion planning.

use super::{JointKind, JointOrigin, LINKS, joint_origins};
use crate::kinematics::transform::Pose;
use crate::kinematics::{JointLimits, Robot};
use quick_xml::Writer;
use quick_xml::events::{BytesDecl, BytesText, Event};

/// What the URDF says besides the chain.
#[derive(Debug, Clone)]
pub struct UrdfOptions {
    /// The `<robot name>`.
    pub name: String,
    /// The revolute joints' `<limit lower upper>`.
    pub limits: JointLimits,
    /// Lines of the leading comment (where the errors came from).
    pub comments: Vec<String>,
}

impl Default for UrdfOptions {
    fn default() -> Self {
        UrdfOptions { name: "puma560_calibrated".into(), limits: JointLimits::PUMA560, comments: Vec::new() }
    }
}

/// `xyz` (metres) and `rpy` (rad) of an origin given in mm: the fixed-axis roll,
/// pitch, yaw of URDF, which are nalgebra's Euler angles (`R = Rz(yaw) ·
/// Ry(pitch) · Rx(roll)`).
pub fn xyz_rpy(origin: &Pose) -> ([f64; 3], [f64; 3]) {
    let p = origin.translation.vector / 1000.0;
    let (roll, pitch, yaw) = origin.rotation.euler_angles();
    ([p.x, p.y, p.z], [roll, pitch, yaw])
}

/// Three numbers as an attribute value. `{}` prints the shortest decimal that
/// reads back as the same f64, so the file loses nothing of the model.
fn triple(v: [f64; 3]) -> String {
    // Adding 0.0 turns −0 into 0, which reads the same and looks less odd.
    let [x, y, z] = v.map(|c| c + 0.0);
    format!("{x} {y} {z}")
}

/// A comment's text: XML forbids `--` inside one.
fn comment(text: &str) -> Event<'static> {
    let mut t = text.replace("--", "- -");
    if t.ends_with('-') {
        t.push(' ');
    }
    Event::Comment(BytesText::from_escaped(format!(" {t} ")))
}

/// The URDF of `robot` (normally [`super::calibrated`]'s).
pub fn to_urdf(robot: &Robot, options: &UrdfOptions) -> String {
    write(robot, options).expect("writing XML into memory cannot fail")
}

fn write(robot: &Robot, options: &UrdfOptions) -> std::io::Result<String> {
    let mut w = Writer::new_with_indent(Vec::new(), b' ', 2);
    w.write_event(Event::Decl(BytesDecl::new("1.0", Some("utf-8"), None)))?;
    for line in &options.comments {
        w.write_event(comment(line))?;
    }
    w.write_event(comment("Frames (probecal::export): world -> base_link holds A0 BOFF (D-H frame 0 in the world);"))?;
    w.write_event(comment("joint_i turns about z by the controller's joint reading Ji; link_i is D-H frame i-1 turned by Ji;"))?;
    w.write_event(comment("flange is D-H frame 6; tool0 is the TOOL frame (the probe's ball centre). Metres, radians."))?;
    w.create_element("robot").with_attribute(("name", options.name.as_str())).write_inner_content(|w| {
        for link in LINKS {
            w.create_element("link").with_attribute(("name", link)).write_empty()?;
        }
        for joint in joint_origins(robot) {
            write_joint(w, &joint, &options.limits)?;
        }
        Ok(())
    })?;
    let mut text = String::from_utf8(w.into_inner()).expect("the writer was given UTF-8 only");
    text.push('\n');
    Ok(text)
}

fn write_joint(w: &mut Writer<Vec<u8>>, joint: &JointOrigin, limits: &JointLimits) -> std::io::Result<()> {
    let kind = match joint.kind {
        JointKind::Revolute(_) => "revolute",
        JointKind::Fixed => "fixed",
    };
    let (xyz, rpy) = xyz_rpy(&joint.origin);
    w.create_element("joint").with_attributes([("name", joint.name), ("type", kind)]).write_inner_content(|w| {
        w.create_element("parent").with_attribute(("link", joint.parent)).write_empty()?;
        w.create_element("child").with_attribute(("link", joint.child)).write_empty()?;
        w.create_element("origin").with_attributes([("xyz", triple(xyz).as_str()), ("rpy", triple(rpy).as_str())]).write_empty()?;
        if let JointKind::Revolute(i) = joint.kind {
            let i = usize::from(i) - 1;
            w.create_element("axis").with_attribute(("xyz", "0 0 1")).write_empty()?;
            w.write_event(comment("effort and velocity are not known to a kinematic calibration: set them from the data sheet"))?;
            let (lower, upper) = (limits.min_deg[i].to_radians().to_string(), limits.max_deg[i].to_radians().to_string());
            w.create_element("limit").with_attributes([("lower", lower.as_str()), ("upper", upper.as_str()), ("effort", "0"), ("velocity", "0")]).write_empty()?;
        }
        Ok(())
    })?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kinematics::transform::{rot_x, rot_y, rot_z, trans};

    /// `rpy` is fixed-axis roll, pitch, yaw: the pose rebuilt as
    /// `Rz(yaw) · Ry(pitch) · Rx(roll)` is the pose.
    #[test]
    fn rpy_is_urdfs_fixed_axis_convention() {
        let pose = trans(100.0, -20.0, 5.0) * rot_z(0.7) * rot_y(-0.4) * rot_x(1.9);
        let (xyz, [r, p, y]) = xyz_rpy(&pose);
        assert_eq!(xyz.map(|v| (v * 1e6).round() / 1e6), [0.1, -0.02, 0.005]);
        let back = rot_z(y) * rot_y(p) * rot_x(r);
        assert!(back.rotation.angle_to(&pose.rotation) < 1e-12, "{r} {p} {y}");
    }

    #[test]
    fn comments_never_hold_a_double_hyphen() {
        let robot = crate::kinematics::presets::puma560_probe();
        let text = to_urdf(&robot, &UrdfOptions { comments: vec!["from a--b.json -".into()], ..UrdfOptions::default() });
        let inner: Vec<&str> = text.split("<!--").skip(1).map(|c| c.split("-->").next().unwrap()).collect();
        assert!(!inner.is_empty() && inner.iter().all(|c| !c.contains("--") && !c.ends_with('-')), "{inner:?}");
    }
}
