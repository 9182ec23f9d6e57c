// Temporary search for plan start locations (not committed).
use probecal::kinematics::inverse::*;
use probecal::kinematics::presets::puma560_probe;
use probecal::kinematics::val2::Location;
use nalgebra::Vector3;
fn main() {
    let r = puma560_probe();
    let args: Vec<f64> = std::env::args().skip(1).map(|a| a.parse().unwrap()).collect();
    // point(3) normal(3) u(3) size(2) ru rv
    let p0 = Vector3::new(args[0], args[1], args[2]);
    let n = Vector3::new(args[3], args[4], args[5]);
    let u = Vector3::new(args[6], args[7], args[8]);
    let v = n.cross(&u);
    let (su, sv, ru, rv) = (args[9], args[10], args[11], args[12]);
    let mut best = (0, String::new());
    for o in (-180..180).step_by(30) { for a in (-90..=90).step_by(15) {
        let (o, a) = (o as f64, a as f64);
        // tool axis must point against the normal (into the plate) within 60 deg
        let z = Location::new(0.,0.,0.,o,a,0.).to_pose().rotation * Vector3::z();
        if z.dot(&(-n)) < 0.5 { continue; }
        for iu in -4..=4 { for iv in -4..=4 {
            let cu = iu as f64 / 4.0 * (su / 2.0 - ru); let cv = iv as f64 / 4.0 * (sv / 2.0 - rv);
            if su / 2.0 < ru || sv / 2.0 < rv { continue; }
            let c = p0 + u * cu + v * cv + n * 7.0;
            for cfg in [Configuration::READY] {
                let mut ok = 0;
                for du in [-1.0, 0.0, 1.0] { for dv in [-1.0, 0.0, 1.0] { for (dO, dA, dT) in [(-20.0, -10.0, -20.0), (20.0, 0.0, 20.0), (0.0, -5.0, 0.0)] {
                    let q = c + u * du * ru + v * dv * rv;
                    let loc = Location::new(q.x, q.y, q.z, o + dO, (a + dA).min(90.0), dT);
                    if [Wrist::Down, Wrist::Up].iter().any(|&w| inverse(&r, &loc.to_pose(), Configuration { wrist: w, ..cfg }, &JointLimits::PUMA560).is_ok()) { ok += 1; }
                }}}
                if ok > best.0 { best = (ok, format!("{ok}/27 start [{:.1}, {:.1}, {:.1}, {o}, {a}, 0] {cfg}", c.x, c.y, c.z)); }
            }
        }}
    }}
    println!("{}", best.1);
}
