//! Writes a synthetic VAL II location listing: `n` seeded random postures of the
//! PUMA 560 probe model (thesis Table 5.1) with a controller TOOL offset that
//! differs from the model's, each recorded both ways (`loc[i]` and `#loc[i]`) at
//! the controller's print resolution. `probecal check-listing --fit-tool` must
//! recover the offset from it.
//!
//! `cargo run --example make_listing -- OUT [SEED] [N] [TOOL_X,TOOL_Y,TOOL_Z]`
//! (the committed `scripts/listings/probe_tool_fit.lst` is seed 42, 24 postures,
//! TOOL 4.75,-0.62,301.86).

use probecal::kinematics::listing::{Entry, Listing, Value};
use probecal::kinematics::presets::puma560_probe;
use probecal::kinematics::{JointLimits, JointsDeg, Location, Tool};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let out = args.first().ok_or_else(|| anyhow::anyhow!("usage: make_listing OUT [SEED] [N] [X,Y,Z]"))?;
    let seed: u64 = args.get(1).map(|s| s.parse()).transpose()?.unwrap_or(42);
    let n: usize = args.get(2).map(|s| s.parse()).transpose()?.unwrap_or(24);
    let tool = match args.get(3) {
        Some(s) => {
            let v: Vec<f64> = s.split(',').map(str::parse).collect::<Result<_, _>>()?;
            anyhow::ensure!(v.len() == 3, "TOOL is X,Y,Z");
            Tool::offset(v[0], v[1], v[2])
        }
        None => Tool::offset(4.75, -0.62, 301.86),
    };
    let robot = puma560_probe().with_tool(tool);
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut entries = Vec::new();
    let mut i = 0;
    while i < n {
        // Postures well inside the PUMA's joint ranges, away from the wrist
        // singularity (|J5| ≥ 15°), the tool somewhere in front of the robot.
        let mut deg = [
            rng.random_range(-90.0..90.0),
            rng.random_range(-160.0..-20.0),
            rng.random_range(20.0..200.0),
            rng.random_range(-100.0..160.0),
            rng.random_range(15.0..95.0),
            rng.random_range(-180.0..180.0),
        ];
        if rng.random_bool(0.5) {
            deg[4] = -deg[4];
        }
        // The controller prints the joints to 0.001°; the location here is computed
        // from the printed joints, so the only error the listing carries is the
        // 0.01 mm / 0.001° print rounding of the location itself.
        let joints = JointsDeg(deg).rounded();
        if JointLimits::PUMA560.check(&joints.to_rad()).is_err() {
            continue;
        }
        i += 1;
        let location = Location::from_pose(&robot.fk(&joints.to_rad())).rounded();
        let name = format!("loc[{i}]");
        entries.push(Entry { name: name.clone(), line: 0, value: Value::Transformation(location) });
        entries.push(Entry { name, line: 0, value: Value::PrecisionPoint(joints) });
    }
    let comments = [
        "Synthetic listing: PUMA 560 probe model (thesis Table 5.1) with the controller TOOL".to_string(),
        format!("offset ({}, {}, {}) mm instead of the model's (5, 0, 302.34); {n} seeded random postures (seed {seed}).", tool.x, tool.y, tool.z),
        "Joints printed to 0.001 deg; each location computed from the printed joints, then printed".to_string(),
        "to 0.01 mm and 0.001 deg: print rounding is its only error.".to_string(),
        format!("Made by `cargo run --example make_listing -- OUT {seed} {n} {},{},{}`.", tool.x, tool.y, tool.z),
    ];
    std::fs::write(out, Listing { entries }.to_text(&comments))?;
    Ok(())
}
