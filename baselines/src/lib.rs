//! Reference controllers of spherical-gym and a Mamdani fuzzy inference engine.

pub mod fuzzy;
