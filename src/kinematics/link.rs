//! One link of a serial chain: the Denavit–Hartenberg transform of Eq. 3.3–3.4,
//! extended by Hayati's β rotation to the modified link of Eq. 3.36.
//!
//! `A = Rot(z, θ + offset) · Trans(0, 0, d) · Trans(a, 0, 0) · Rot(x, α) · Rot(y, β)`.
//! With β = 0 this is the standard link of Eq. 3.4. (Eq. 3.36 prints element (3,1)
//! as 0; the product, and Appendix 1's code, give −cos α · sin β.)

use super::transform::{Pose, rot_x, rot_y, rot_z, trans};
use serde::{Deserialize, Serialize};

/// The five geometric parameters of a revolute link. Lengths in mm, angles in rad.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Link {
    /// Link length along the rotated x axis.
    pub a: f64,
    /// Link offset along the previous z axis.
    pub d: f64,
    /// Twist about the new x axis.
    pub alpha: f64,
    /// Joint offset: added to the joint reading to give the D-H angle θ. Zero for
    /// the PUMA's nominal model (VAL II prints the D-H angles themselves); its
    /// error is the Δθ the identifier finds.
    pub theta_offset: f64,
    /// Hayati's rotation about the new y axis; zero except where it replaces `d`
    /// for a pair of parallel joint axes.
    pub beta: f64,
}

impl Link {
    /// A standard D-H link (β = 0, no joint offset).
    pub const fn dh(a: f64, d: f64, alpha: f64) -> Self {
        Link { a, d, alpha, theta_offset: 0.0, beta: 0.0 }
    }

    /// The link transform `A(q)` for joint reading `q` (rad).
    pub fn transform(&self, q: f64) -> Pose {
        // Built from the primitives so that the order of Eq. 3.36 is visible; the
        // benchmark shows this costs well under a microsecond per chain.
        let mut t = rot_z(q + self.theta_offset) * trans(self.a, 0.0, self.d) * rot_x(self.alpha);
        if self.beta != 0.0 {
            t *= rot_y(self.beta);
        }
        t
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Eq. 3.36 element by element (with the corrected (3,1) element).
    #[test]
    fn modified_link_matches_eq_3_36() {
        let l = Link { a: 12.0, d: -7.0, alpha: 0.4, theta_offset: 0.0, beta: -0.3 };
        let th: f64 = 0.9;
        let m = l.transform(th).to_homogeneous();
        let (ct, st, ca, sa, cb, sb) = (th.cos(), th.sin(), l.alpha.cos(), l.alpha.sin(), l.beta.cos(), l.beta.sin());
        let expected = nalgebra::Matrix4::new(
            ct * cb - st * sa * sb, -st * ca, ct * sb + st * sa * cb, l.a * ct,
            st * cb + ct * sa * sb, ct * ca, st * sb - ct * sa * cb, l.a * st,
            -ca * sb, sa, ca * cb, l.d,
            0.0, 0.0, 0.0, 1.0,
        );
        assert!((m - expected).abs().max() < 1e-12, "{m} vs {expected}");
    }

    /// Eq. 3.4 for β = 0.
    #[test]
    fn standard_link_matches_eq_3_4() {
        let l = Link::dh(431.8, 149.09, -0.7);
        let th: f64 = -2.1;
        let m = l.transform(th).to_homogeneous();
        let (ct, st, ca, sa) = (th.cos(), th.sin(), l.alpha.cos(), l.alpha.sin());
        let expected = nalgebra::Matrix4::new(
            ct, -st * ca, st * sa, l.a * ct,
            st, ct * ca, -ct * sa, l.a * st,
            0.0, sa, ca, l.d,
            0.0, 0.0, 0.0, 1.0,
        );
        assert!((m - expected).abs().max() < 1e-12);
    }
}
