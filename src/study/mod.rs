//! The thesis's simulation studies, above the product path: they generate data
//! on a known true robot (the simulated world or CMM of [`crate::sim`]), run
//! the identifier and the compensators on it, and measure against the truth.
//! The product path (the agent's collection, [`crate::identify`],
//! [`crate::compensate`]) never imports this module; the report takes its
//! results as data.
//!
//! * [`planes`]: the plane-constraint study of §5.5.1 (Figure 5.3, Tables
//!   5.2–5.5).
//! * [`volumetric`]: the true volumetric accuracy of a model against a known
//!   true robot — raw, rigid- and similarity-aligned — over the calibration
//!   volume of §5.5.1 and, for a simulated run, near the plates and over the
//!   touches' box.
//! * [`cmm`]: the full-pose study of Chapter 4 on the simulated CMM (§4.4–4.5,
//!   Tables 4.3–4.7, Figures 4.9–4.10).
//! * [`accuracy_model`]: Chapter 6's generic accuracy model against kinematic
//!   calibration (§6.2, §6.5, Tables 6.1–6.2).
//! * [`inverse_compensation`]: §7.2.2's inverse compensation by Pi-sigma
//!   networks (Table 7.1).
//! * [`compensation`]: the model-based compensation studies of §7.3.3–7.3.4
//!   (Tables 7.3–7.5, Figures 7.8–7.10).

pub mod accuracy_model;
pub mod cmm;
pub mod compensation;
pub mod inverse_compensation;
pub mod planes;
pub mod volumetric;
