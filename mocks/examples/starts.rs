//! Prints the joints of each scenario's stored locations in all eight
//! configurations (nominal model, the scenario's TOOL), to choose where the arm
//! starts: `cargo run -p puma-mock --example starts`.
use probecal::kinematics::presets::PUMA560_LINKS;
use probecal::kinematics::val2::Location;
use probecal::kinematics::{JointLimits, Robot, inverse_all};
fn main() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios");
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        let s = puma_mock::Scenario::load(&p).unwrap();
        let t = s.controller.tool;
        let tool = Location::new(t[0], t[1], t[2], t[3], t[4], t[5]).to_pose();
        for (name, v) in &s.controller.locations {
            let pose = Location::new(v[0], v[1], v[2], v[3], v[4], v[5]).to_pose() * tool.inverse();
            for (c, r) in inverse_all(&Robot::new(PUMA560_LINKS), &pose, &JointLimits::PUMA560) {
                match r {
                    Ok(q) => println!("{} {name} {c}: {:?}", s.name, q.map(|x| (x.to_degrees() * 1000.0).round() / 1000.0)),
                    Err(e) => println!("{} {name} {c}: {e}", s.name),
                }
            }
        }
    }
}
