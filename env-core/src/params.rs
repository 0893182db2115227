//! Physical parameters of the actuator: the nominal model and the values of a sampled true plant.

use serde::{Deserialize, Serialize};

use crate::dynamics::Inertia;
use crate::error::{check_positive, check_range, ConfigError};

/// Physical parameters of one spherical actuator (all per generalized axis α, β, γ).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlantParams {
    /// Principal inertia of the rotor, kg·m².
    pub inertia: Inertia,
    /// Viscous friction coefficient b, N·m·s/rad.
    pub viscous_nms_per_rad: [f64; 3],
    /// Coulomb friction level τc, N·m (smoothed as τc·tanh(q̇/v_s)).
    pub coulomb_nm: [f64; 3],
    /// Smoothing velocity v_s of the Coulomb term, rad/s.
    pub coulomb_velocity_rad_s: f64,
    /// Torque gain of the actuator (1 = exact); the applied torque is gain·τ_cmd.
    pub torque_gain: [f64; 3],
    /// Time constant of the first-order current loop, s (0 = no lag).
    pub actuator_lag_s: f64,
    /// Saturation level τ_max of the commanded torque, N·m.
    pub torque_limit_nm: [f64; 3],
    /// Unbalance m·g·d of a centre-of-mass offset along the shaft, N·m (0 = balanced rotor).
    pub unbalance_nm: f64,
}

impl PlantParams {
    /// The design's nominal actuator (docs/design.md#plant-model).
    pub const NOMINAL: PlantParams = PlantParams {
        inertia: Inertia::DEFAULT,
        viscous_nms_per_rad: [2e-3; 3],
        coulomb_nm: [0.02; 3],
        coulomb_velocity_rad_s: 0.02,
        torque_gain: [1.0; 3],
        actuator_lag_s: 0.0,
        torque_limit_nm: [1.5; 3],
        unbalance_nm: 0.0,
    };

    /// Validates every field, naming the offending one.
    pub fn validate(&self) -> Result<(), ConfigError> {
        self.inertia.validate().map_err(|e| e.within("inertia"))?;
        for i in 0..3 {
            check_range(
                &format!("viscous_nms_per_rad[{i}]"),
                self.viscous_nms_per_rad[i],
                0.0,
                10.0,
                "N·m·s/rad",
            )?;
            check_range(&format!("coulomb_nm[{i}]"), self.coulomb_nm[i], 0.0, 10.0, "N·m")?;
            check_range(&format!("torque_gain[{i}]"), self.torque_gain[i], 0.1, 10.0, "")?;
            check_positive(&format!("torque_limit_nm[{i}]"), self.torque_limit_nm[i], 1000.0, "N·m")?;
        }
        check_positive("coulomb_velocity_rad_s", self.coulomb_velocity_rad_s, 10.0, "rad/s")?;
        check_range("actuator_lag_s", self.actuator_lag_s, 0.0, 1.0, "s")?;
        check_range("unbalance_nm", self.unbalance_nm, 0.0, 10.0, "N·m")
    }
}

impl Default for PlantParams {
    fn default() -> Self {
        Self::NOMINAL
    }
}

/// The values of a true plant drawn at a reset; the rest of it is the nominal model's
/// ([`SampledPlant::params`]). An environment keeps these 72 bytes instead of the 144 of a
/// [`PlantParams`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SampledPlant {
    /// Principal inertia, kg·m²: the nominal one times the scale drawn for each axis.
    pub inertia: Inertia,
    /// Scale s of the nominal viscous and Coulomb friction, dimensionless.
    pub friction_scale: f64,
    /// Torque gain per axis: the nominal gain times the gain error drawn for the axis.
    pub torque_gain: [f64; 3],
    /// Time constant of the current loop, s.
    pub actuator_lag_s: f64,
    /// Unbalance m·g·d, N·m.
    pub unbalance_nm: f64,
}

impl SampledPlant {
    /// The true plant: the drawn values, friction b·s and τc·s per axis (the products the draw
    /// itself formed before, so the same bits), the smoothing velocity and torque limits of
    /// `nominal`.
    #[inline(always)]
    pub fn params(&self, nominal: &PlantParams) -> PlantParams {
        let s = self.friction_scale;
        PlantParams {
            inertia: self.inertia,
            viscous_nms_per_rad: nominal.viscous_nms_per_rad.map(|b| b * s),
            coulomb_nm: nominal.coulomb_nm.map(|c| c * s),
            coulomb_velocity_rad_s: nominal.coulomb_velocity_rad_s,
            torque_gain: self.torque_gain,
            actuator_lag_s: self.actuator_lag_s,
            torque_limit_nm: nominal.torque_limit_nm,
            unbalance_nm: self.unbalance_nm,
        }
    }
}
