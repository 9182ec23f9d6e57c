//! Named kinematic parameters, parameter sets (masks) and parameter vectors.
//!
//! A parameter is named as the thesis tables name it: `a2`, `d4`, `alpha3`,
//! `theta6`, `beta2` for link parameters (link 0 is the base link of Table 4.4) and
//! `tool_x`, `tool_y`, `tool_z`, `tool_roll`, `tool_pitch`, `tool_yaw` for the TOOL
//! transform. A [`ParamSet`] is an ordered choice of parameters — the columns of a
//! special Jacobian and the unknowns of an identification. The thesis's sets:
//!
//! * [`ParamSet::probe_position`]: the 23 parameters of position-only probe
//!   calibration (§5.5): Δβ2 replaces Δd2, the other β are fixed, the tool is
//!   merged into link 6 (its position is carried by a6, d6, θ6) and α6 is fixed.
//! * [`ParamSet::full_pose_standard`]: the 24 D-H parameters of Table 4.2.
//! * [`ParamSet::full_pose_with_base`]: the 28 of Table 4.5 — link 0 and links
//!   1–6 of the modified model, with β2 in place of d2.

use serde::{Deserialize, Serialize};
use std::fmt;
use std::str::FromStr;

/// Which of a link's five parameters.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub enum LinkParam {
    A,
    D,
    Alpha,
    Theta,
    Beta,
}

impl LinkParam {
    pub const ALL: [LinkParam; 5] = [LinkParam::A, LinkParam::D, LinkParam::Alpha, LinkParam::Theta, LinkParam::Beta];

    fn prefix(self) -> &'static str {
        match self {
            LinkParam::A => "a",
            LinkParam::D => "d",
            LinkParam::Alpha => "alpha",
            LinkParam::Theta => "theta",
            LinkParam::Beta => "beta",
        }
    }

    /// Lengths are in mm, the rest in rad.
    pub fn is_length(self) -> bool {
        matches!(self, LinkParam::A | LinkParam::D)
    }
}

/// One of the six parameters of the TOOL transform
/// `Trans(x, y, z) · Rot(z, yaw) · Rot(y, pitch) · Rot(x, roll)` in frame-6 axes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub enum ToolParam {
    X,
    Y,
    Z,
    Roll,
    Pitch,
    Yaw,
}

impl ToolParam {
    pub const ALL: [ToolParam; 6] = [ToolParam::X, ToolParam::Y, ToolParam::Z, ToolParam::Roll, ToolParam::Pitch, ToolParam::Yaw];

    fn name(self) -> &'static str {
        match self {
            ToolParam::X => "tool_x",
            ToolParam::Y => "tool_y",
            ToolParam::Z => "tool_z",
            ToolParam::Roll => "tool_roll",
            ToolParam::Pitch => "tool_pitch",
            ToolParam::Yaw => "tool_yaw",
        }
    }

    pub fn is_length(self) -> bool {
        matches!(self, ToolParam::X | ToolParam::Y | ToolParam::Z)
    }
}

/// A single kinematic parameter of a robot chain.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum ParamId {
    /// A parameter of link `link` (0 is the base link of Table 4.4, 1–6 the arm).
    Link { link: u8, param: LinkParam },
    Tool(ToolParam),
}

impl ParamId {
    pub const fn link(link: u8, param: LinkParam) -> Self {
        ParamId::Link { link, param }
    }

    /// True for a length (mm), false for an angle (rad).
    pub fn is_length(self) -> bool {
        match self {
            ParamId::Link { param, .. } => param.is_length(),
            ParamId::Tool(t) => t.is_length(),
        }
    }

    /// The unit the parameter is stated in.
    pub fn unit(self) -> &'static str {
        if self.is_length() { "mm" } else { "rad" }
    }
}

impl fmt::Display for ParamId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ParamId::Link { link, param } => write!(f, "{}{}", param.prefix(), link),
            ParamId::Tool(t) => f.write_str(t.name()),
        }
    }
}

/// A parameter name that is not one of ours.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown kinematic parameter {name:?}: expected a link parameter a0–a6, d0–d6, alpha0–alpha6, theta0–theta6, beta0–beta6, or tool_x/y/z/roll/pitch/yaw")]
pub struct UnknownParam {
    pub name: String,
}

impl FromStr for ParamId {
    type Err = UnknownParam;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let err = || UnknownParam { name: s.to_string() };
        if let Some(t) = ToolParam::ALL.iter().find(|t| t.name() == s) {
            return Ok(ParamId::Tool(*t));
        }
        // Longest prefixes first, so that "alpha2" is not read as "a" + "lpha2".
        for param in [LinkParam::Alpha, LinkParam::Theta, LinkParam::Beta, LinkParam::A, LinkParam::D] {
            if let Some(rest) = s.strip_prefix(param.prefix()) {
                let link: u8 = rest.parse().map_err(|_| err())?;
                if link > 6 || rest.len() != 1 {
                    return Err(err());
                }
                return Ok(ParamId::Link { link, param });
            }
        }
        Err(err())
    }
}

impl Serialize for ParamId {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.collect_str(self)
    }
}

impl<'de> Deserialize<'de> for ParamId {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let s = String::deserialize(d)?;
        s.parse().map_err(serde::de::Error::custom)
    }
}

/// An ordered set of parameters: the unknowns of an identification, the columns
/// of its Jacobian.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(transparent)]
pub struct ParamSet {
    ids: Vec<ParamId>,
}

impl ParamSet {
    /// A set from a list; duplicates are dropped, the first occurrence kept.
    pub fn new(ids: impl IntoIterator<Item = ParamId>) -> Self {
        let mut out: Vec<ParamId> = Vec::new();
        for id in ids {
            if !out.contains(&id) {
                out.push(id);
            }
        }
        ParamSet { ids: out }
    }

    /// Parses a comma-separated list of names, e.g. `"a2,beta2,theta6"`.
    pub fn parse_list(list: &str) -> Result<Self, UnknownParam> {
        let ids = list.split(',').map(str::trim).filter(|s| !s.is_empty()).map(str::parse).collect::<Result<Vec<_>, _>>()?;
        Ok(ParamSet::new(ids))
    }

    /// Every link parameter of links `first..=6` and, if `tool`, the six tool
    /// parameters: the columns of the complete special Jacobian.
    pub fn everything(first_link: u8, tool: bool) -> Self {
        let mut ids = Vec::new();
        for link in first_link..=6 {
            for p in LinkParam::ALL {
                ids.push(ParamId::link(link, p));
            }
        }
        if tool {
            ids.extend(ToolParam::ALL.map(ParamId::Tool));
        }
        ParamSet { ids }
    }

    /// The 23 parameters of position-only calibration with the probe (§5.5).
    pub fn probe_position() -> Self {
        let mut ids = Vec::new();
        for link in 1..=6u8 {
            ids.push(ParamId::link(link, LinkParam::A));
            ids.push(ParamId::link(link, if link == 2 { LinkParam::Beta } else { LinkParam::D }));
            if link != 6 {
                ids.push(ParamId::link(link, LinkParam::Alpha));
            }
            ids.push(ParamId::link(link, LinkParam::Theta));
        }
        ParamSet { ids }
    }

    /// The 24 standard D-H parameters a, d, α, θ of links 1–6 (Table 4.2).
    pub fn full_pose_standard() -> Self {
        let mut ids = Vec::new();
        for link in 1..=6u8 {
            for p in [LinkParam::A, LinkParam::D, LinkParam::Alpha, LinkParam::Theta] {
                ids.push(ParamId::link(link, p));
            }
        }
        ParamSet { ids }
    }

    /// The 28 parameters of Table 4.5: the base link 0 (a, d, α, θ) and links 1–6 of
    /// the modified model, with β2 in place of d2.
    pub fn full_pose_with_base() -> Self {
        let mut ids = Vec::new();
        for link in 0..=6u8 {
            for p in [LinkParam::A, LinkParam::D, LinkParam::Alpha, LinkParam::Theta] {
                let p = if link == 2 && p == LinkParam::D { LinkParam::Beta } else { p };
                ids.push(ParamId::link(link, p));
            }
        }
        ParamSet { ids }
    }

    /// This set without the given parameters (a mask that fixes them).
    pub fn without(&self, fixed: &[ParamId]) -> Self {
        ParamSet { ids: self.ids.iter().copied().filter(|id| !fixed.contains(id)).collect() }
    }

    /// This set with further parameters appended.
    pub fn with(&self, more: &[ParamId]) -> Self {
        ParamSet::new(self.ids.iter().copied().chain(more.iter().copied()))
    }

    pub fn ids(&self) -> &[ParamId] {
        &self.ids
    }

    pub fn len(&self) -> usize {
        self.ids.len()
    }

    pub fn is_empty(&self) -> bool {
        self.ids.is_empty()
    }

    pub fn index_of(&self, id: ParamId) -> Option<usize> {
        self.ids.iter().position(|&i| i == id)
    }

    pub fn contains(&self, id: ParamId) -> bool {
        self.ids.contains(&id)
    }

    pub fn iter(&self) -> impl Iterator<Item = ParamId> + '_ {
        self.ids.iter().copied()
    }

    /// The lowest link number the set touches, if any (0: it needs the base link).
    pub fn lowest_link(&self) -> Option<u8> {
        self.ids.iter().filter_map(|id| match id {
            ParamId::Link { link, .. } => Some(*link),
            ParamId::Tool(_) => None,
        }).min()
    }
}

/// Values for the parameters of a set: errors Δρ, or absolute values.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ParamVector {
    pub set: ParamSet,
    pub values: Vec<f64>,
}

impl ParamVector {
    pub fn zeros(set: ParamSet) -> Self {
        let n = set.len();
        ParamVector { set, values: vec![0.0; n] }
    }

    /// Panics if the lengths differ: the two halves of a parameter vector are made
    /// together by this crate, never read separately from outside.
    pub fn new(set: ParamSet, values: Vec<f64>) -> Self {
        assert_eq!(set.len(), values.len(), "parameter vector: {} names for {} values", set.len(), values.len());
        ParamVector { set, values }
    }

    /// Errors drawn uniformly in ±`linear_mm` for lengths and ±`angular_rad` for
    /// angles, as the thesis induces them (Tables 5.2 and 5.4).
    pub fn uniform(set: ParamSet, linear_mm: f64, angular_rad: f64, rng: &mut impl rand::Rng) -> Self {
        let values = set
            .iter()
            .map(|id| {
                let bound = if id.is_length() { linear_mm } else { angular_rad };
                if bound > 0.0 { rng.random_range(-bound..=bound) } else { 0.0 }
            })
            .collect();
        ParamVector { set, values }
    }

    pub fn get(&self, id: ParamId) -> Option<f64> {
        self.set.index_of(id).map(|i| self.values[i])
    }

    pub fn iter(&self) -> impl Iterator<Item = (ParamId, f64)> + '_ {
        self.set.iter().zip(self.values.iter().copied())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_round_trip() {
        for id in ParamSet::everything(0, true).iter() {
            let name = id.to_string();
            assert_eq!(name.parse::<ParamId>().unwrap(), id, "{name}");
        }
        assert!("a7".parse::<ParamId>().is_err());
        assert!("alpha".parse::<ParamId>().is_err());
        assert!("gamma2".parse::<ParamId>().is_err());
        assert!("a12".parse::<ParamId>().is_err());
    }

    /// §5.5: "The total number of identifiable kinematic parameters is therefore 23."
    #[test]
    fn probe_set_is_the_thesis_23() {
        let set = ParamSet::probe_position();
        assert_eq!(set.len(), 23);
        assert!(set.contains("beta2".parse().unwrap()));
        assert!(!set.contains("d2".parse().unwrap()));
        assert!(!set.contains("alpha6".parse().unwrap()));
        assert!(set.contains("theta6".parse().unwrap()));
    }

    /// Table 4.5 has 7 rows (links 0–6) of a, d (β for link 2), α, θ.
    #[test]
    fn full_pose_with_base_is_table_4_5() {
        let set = ParamSet::full_pose_with_base();
        assert_eq!(set.len(), 28);
        assert!(set.contains("theta0".parse().unwrap()));
        assert!(set.contains("beta2".parse().unwrap()));
        assert!(!set.contains("d2".parse().unwrap()));
    }

    #[test]
    fn masks() {
        let set = ParamSet::probe_position().without(&["theta1".parse().unwrap()]);
        assert_eq!(set.len(), 22);
        assert_eq!(ParamSet::parse_list("a2, beta2 ,theta6").unwrap().len(), 3);
        assert!(ParamSet::parse_list("a2,b2").is_err());
    }
}
