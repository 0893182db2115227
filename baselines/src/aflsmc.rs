//! Adaptive fuzzy sliding mode control, AFLSMC (paper eqs. 37–58), with its three parts
//! switchable for ablations.
//!
//! Per axis j, with the supervisor's factor α_j (1 when the supervisor is off):
//!
//! ```text
//! λ'_j = α_j·λ_j,  K'_j = α_j·K_j                                   (eq. 50)
//! s_j  = ė_j + λ'_j·e_j
//! τ    = Ĥ(q)(q̈_d − Λ'ė) + v̂(q, q̇) − f̂ + u_sw
//! f̂_j  = θ_jᵀ ζ(e_j/E_j, ė_j/Ė_j)                                   (eqs. 37, 42)
//! θ̇_j  = γ_j·D_δ(s_j)·ζ_j − σ·θ_j,  |θ_jk| ≤ θ_max                  (eq. 54)
//! u_sw,j = K'_j·FLS(λ'_j e_j/Φ_j, ė_j/Φ_j)   (fuzzy switching, eqs. 41–49)
//!        = −K'_j·sat(s_j/Φ_j)               (without fuzzy switching)
//! ```
//!
//! D_δ(s) = s − δ·sgn(s) outside the dead zone |s| ≤ δ and 0 inside (δ = 0: the paper's law);
//! with σ > 0 (leakage) θ decays towards 0 when s carries no information. Both keep θ from
//! drifting on measurement noise (the paper's law integrates any s, noise included).
//!
//! FLS is the paper's 7 × 7 Mamdani system ([`MamdaniEngine::paper_default`]: anti-diagonal
//! table, AND = min, max-min, centroid over 13 levels), whose output is ≈ −sat(x + y): with
//! x + y = s_j/Φ_j it is a smooth, shaped boundary layer of s without differentiating s. It is
//! evaluated exactly or through its [`LookupSurface`] (`fuzzy_lookup`).
//!
//! Why θ̇ = +γsζ: with H ṡ = F − f̂ − K'φ(s) (F the unknown torque, F ≈ θ*ᵀζ) and
//! V = ½ sᵀHs + Σ_j (θ_j − θ*_j)ᵀ(θ_j − θ*_j)/(2γ_j), the law cancels the θ̃ cross term and leaves
//! V̇ = −Σ K'_j s_j φ(s_j) ≤ 0 (up to the approximation error). Under a constant disturbance
//! torque d, f̂ converges to d (tested).

use env_core::error::ConfigError;
use env_core::observation::DecodedObservation;
use env_core::params::PlantParams;
use env_core::Vec3;
use serde::{Deserialize, Serialize};

use crate::approximator::FuzzyApproximator;
use crate::controller::Controller;
use crate::decode::ObservationNeeds;
use crate::estimator::EstimatorSpec;
use crate::fuzzy::{LookupSurface, MamdaniEngine, MAX_TERMS};
use crate::gains::{axes, check_axes, check_model, check_sliding_gains, check_value};
use crate::model::NominalModel;
use crate::supervisor::FuzzySupervisor;

/// Gains of [`Aflsmc`]. Arrays are per axis (α, β, γ); in JSON a single number sets all three.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AflsmcGains {
    /// Surface slope λ, 1/s, in (0, 1000].
    #[serde(deserialize_with = "axes")]
    pub lambda: [f64; 3],
    /// Switching gain K, N·m, in [0, 100].
    #[serde(deserialize_with = "axes")]
    pub k: [f64; 3],
    /// Boundary-layer scale Φ of the switching inputs (and of sat), rad/s, in (0, 1000].
    #[serde(deserialize_with = "axes")]
    pub phi: [f64; 3],

    /// Part 1: adapt the fuzzy approximator (off: θ = 0, f̂ = 0).
    pub adaptation: bool,
    /// Adaptation rate γ, N·m/(rad/s)/s, in [0, 1e6].
    #[serde(deserialize_with = "axes")]
    pub gamma: [f64; 3],
    /// Projection bound θ_max on every consequent, N·m, in (0, 100].
    pub theta_max: f64,
    /// σ-leakage of the adaptation, 1/s, in [0, 1000] (0: projection only).
    pub leakage: f64,
    /// Dead zone δ of the adaptation on |s|, rad/s, in [0, 1000]: θ learns from
    /// s − δ·sgn(s) where |s| > δ and not at all inside (0: off).
    #[serde(deserialize_with = "axes")]
    pub dead_zone: [f64; 3],
    /// Error scale E of the approximator input e/E, rad, in (0, 10].
    #[serde(deserialize_with = "axes")]
    pub error_scale: [f64; 3],
    /// Rate scale Ė of the approximator input ė/Ė, rad/s, in (0, 1000].
    #[serde(deserialize_with = "axes")]
    pub rate_scale: [f64; 3],
    /// Triangular terms per approximator input (n × n rules), in [2, 16].
    pub basis_terms: usize,

    /// Part 2: the Mamdani switching term (off: −K·sat(s/Φ)).
    pub fuzzy_switching: bool,
    /// Evaluate the Mamdani system through its 121 × 121 bilinear lookup surface.
    pub fuzzy_lookup: bool,

    /// Part 3: the fuzzy supervisor of λ and K (off: α = 1).
    pub supervisor: bool,
    /// Scale Φ_s of the supervisor input |s|/Φ_s, rad/s, in (0, 1000].
    #[serde(deserialize_with = "axes")]
    pub supervisor_scale: [f64; 3],
    /// Lower end of the supervisor's output universe, in (0, 10].
    pub alpha_min: f64,
    /// Upper end of the supervisor's output universe, in (alpha_min, 10].
    pub alpha_max: f64,
    /// Time constant of the first-order filter on α, s, in [0, 10] (0: unfiltered).
    pub alpha_filter_s: f64,
    /// Cut-off of the low-pass filter on the measured rates ė, q̇, Hz, in [0, 1000] (0: off; see
    /// [`crate::filter`]).
    pub rate_filter_hz: f64,
    /// The state estimator in front of the law ([`crate::estimator`]; default `none`).
    pub estimator: EstimatorSpec,
}

impl Default for AflsmcGains {
    /// The `aflsmc` preset (all three parts on).
    fn default() -> Self {
        Self {
            lambda: [30.0; 3],
            k: [0.3; 3],
            phi: [0.15; 3],
            adaptation: true,
            gamma: [100.0; 3],
            theta_max: 0.5,
            leakage: 0.0,
            dead_zone: [0.0; 3],
            error_scale: [0.05; 3],
            rate_scale: [5.0; 3],
            basis_terms: 7,
            fuzzy_switching: true,
            fuzzy_lookup: false,
            supervisor: true,
            supervisor_scale: [0.15; 3],
            alpha_min: 0.5,
            alpha_max: 1.5,
            alpha_filter_s: 0.01,
            rate_filter_hz: 0.0,
            estimator: EstimatorSpec::None,
        }
    }
}

impl AflsmcGains {
    /// Checks every gain, naming the offending field (`gamma[2]`, `alpha_max`, …).
    pub fn validate(&self) -> Result<(), ConfigError> {
        check_sliding_gains(&self.lambda, self.rate_filter_hz, &self.k, &self.phi)?;
        check_axes("gamma", &self.gamma, 0.0, 1e6, false, "N·m·s⁻¹/(rad/s)")?;
        check_value("theta_max", self.theta_max, 0.0, 100.0, true, "N·m")?;
        check_value("leakage", self.leakage, 0.0, 1000.0, false, "1/s")?;
        check_axes("error_scale", &self.error_scale, 0.0, 10.0, true, "rad")?;
        check_axes("rate_scale", &self.rate_scale, 0.0, 1000.0, true, "rad/s")?;
        if !(2..=MAX_TERMS).contains(&self.basis_terms) {
            return Err(ConfigError::new(
                "basis_terms",
                self.basis_terms,
                format!("an integer in [2, {MAX_TERMS}]"),
            ));
        }
        check_axes("supervisor_scale", &self.supervisor_scale, 0.0, 1000.0, true, "rad/s")?;
        check_value("alpha_min", self.alpha_min, 0.0, 10.0, true, "")?;
        if !(self.alpha_max.is_finite() && self.alpha_max > self.alpha_min && self.alpha_max <= 10.0) {
            return Err(ConfigError::new(
                "alpha_max",
                self.alpha_max,
                format!("finite, in (alpha_min = {}, 10]", self.alpha_min),
            ));
        }
        check_value("alpha_filter_s", self.alpha_filter_s, 0.0, 10.0, false, "s")?;
        check_axes("dead_zone", &self.dead_zone, 0.0, 1000.0, false, "rad/s")?;
        self.estimator.validate().map_err(|e| e.within("estimator"))
    }
}

/// The continuous dead zone: s − δ·sgn(s) for |s| > δ, else 0.
#[inline]
fn dead_zone(s: f64, delta: f64) -> f64 {
    if s > delta {
        s - delta
    } else if s < -delta {
        s + delta
    } else {
        0.0
    }
}

/// The Mamdani switching surface, exact or tabulated.
#[derive(Clone, Debug)]
enum SwitchingSurface {
    Exact(Box<MamdaniEngine>),
    Lookup(Box<LookupSurface>),
}

impl SwitchingSurface {
    #[inline]
    fn eval(&self, x: f64, y: f64) -> f64 {
        match self {
            SwitchingSurface::Exact(e) => e.infer(x, y),
            SwitchingSurface::Lookup(l) => l.eval(x, y),
        }
    }
}

/// The adaptive fuzzy sliding mode controller.
#[derive(Clone, Debug)]
pub struct Aflsmc {
    gains: AflsmcGains,
    model: NominalModel,
    dt_s: f64,
    approximators: [FuzzyApproximator; 3],
    surface: Option<SwitchingSurface>,
    supervisor: Option<FuzzySupervisor>,
    /// Filtered supervisor factor per axis.
    alpha: Vec3,
    alpha_primed: bool,
    last_s: Vec3,
    last_estimate: Vec3,
}

impl Aflsmc {
    /// A controller for control period `dt_s` with the nominal model of `nominal`.
    pub fn new(gains: &AflsmcGains, nominal: &PlantParams, dt_s: f64) -> Result<Self, ConfigError> {
        gains.validate()?;
        check_model(nominal, dt_s)?;
        let approx = FuzzyApproximator::new(gains.basis_terms)?;
        let surface = gains.fuzzy_switching.then(|| {
            let engine = MamdaniEngine::paper_default();
            if gains.fuzzy_lookup {
                SwitchingSurface::Lookup(Box::new(LookupSurface::build_default(&engine)))
            } else {
                SwitchingSurface::Exact(Box::new(engine))
            }
        });
        let supervisor = if gains.supervisor {
            Some(FuzzySupervisor::new(gains.alpha_min, gains.alpha_max)?)
        } else {
            None
        };
        Ok(Self {
            gains: gains.clone(),
            model: NominalModel::new(nominal),
            dt_s,
            approximators: [approx.clone(), approx.clone(), approx],
            surface,
            supervisor,
            alpha: Vec3::repeat(1.0),
            alpha_primed: false,
            last_s: Vec3::zeros(),
            last_estimate: Vec3::zeros(),
        })
    }

    /// The gains.
    pub fn gains(&self) -> &AflsmcGains {
        &self.gains
    }

    /// The approximator of axis `j`.
    pub fn approximator(&self, j: usize) -> &FuzzyApproximator {
        &self.approximators[j]
    }

    /// Largest |θ| over all axes, N·m.
    pub fn theta_max_abs(&self) -> f64 {
        self.approximators.iter().map(FuzzyApproximator::theta_max_abs).fold(0.0, f64::max)
    }

    /// The estimate f̂ used in the last `act` call, N·m.
    pub fn last_estimate(&self) -> Vec3 {
        self.last_estimate
    }

    /// The sliding variable s of the last `act` call, rad/s.
    pub fn last_surface(&self) -> Vec3 {
        self.last_s
    }

    /// The supervisor factor α used in the last `act` call.
    pub fn last_alpha(&self) -> Vec3 {
        self.alpha
    }

    /// Supervisor factor α per axis from the surface s computed with the unscaled λ.
    fn update_alpha(&mut self, e: &Vec3, ed: &Vec3) {
        let Some(sup) = &self.supervisor else { return };
        let g = &self.gains;
        let r: [f64; 3] =
            std::array::from_fn(|j| ((ed[j] + g.lambda[j] * e[j]) / g.supervisor_scale[j]).abs());
        let raw = Vec3::from(sup.alpha_lanes(r));
        if !self.alpha_primed || g.alpha_filter_s == 0.0 {
            self.alpha = raw;
            self.alpha_primed = true;
        } else {
            let c = self.dt_s / (g.alpha_filter_s + self.dt_s);
            self.alpha += (raw - self.alpha) * c;
        }
    }
}

impl Controller for Aflsmc {
    /// The nominal model reads the measured angles q; the reference enters through e, ė, q̈_d.
    fn needs(&self) -> ObservationNeeds {
        ObservationNeeds::NO_REFERENCE_ANGLES
    }

    fn reset(&mut self) {
        self.approximators.iter_mut().for_each(FuzzyApproximator::reset);
        self.alpha = Vec3::repeat(1.0);
        self.alpha_primed = false;
        self.last_s = Vec3::zeros();
        self.last_estimate = Vec3::zeros();
    }

    fn act(&mut self, obs: &DecodedObservation) -> Vec3 {
        let accel = self.commanded_acceleration(obs);
        let tau = self.model.inverse_dynamics(&obs.q, &obs.qd, &accel);
        self.finish_act(obs, tau)
    }
}

impl Aflsmc {
    /// The scaled surface slopes λ'_j = α_j·λ_j of the current supervisor factor, 1/s.
    #[inline]
    fn scaled_lambda(&self) -> Vec3 {
        Vec3::from_fn(|j, _| self.gains.lambda[j] * self.alpha[j])
    }

    /// The first half of [`Controller::act`]: the supervisor factor α updated, and the returned
    /// acceleration a = q̈_d − Λ'ė, rad/s², whose nominal inverse dynamics Ĥ(q)·a + v̂
    /// [`finish_act`](Self::finish_act) takes (the closed loop evaluates it for a lane group at
    /// once).
    #[inline]
    pub fn commanded_acceleration(&mut self, obs: &DecodedObservation) -> Vec3 {
        self.update_alpha(&obs.e, &obs.ed);
        obs.qdd_ref - self.scaled_lambda().component_mul(&obs.ed)
    }

    /// The second half of [`Controller::act`]: τ = `tau` + u_sw − f̂ (and the adaptation step),
    /// with `tau` = Ĥ(q)·a + v̂ (N·m) at the acceleration the preceding
    /// [`commanded_acceleration`](Self::commanded_acceleration) of the same `obs` returned.
    #[inline]
    pub fn finish_act(&mut self, obs: &DecodedObservation, mut tau: Vec3) -> Vec3 {
        let (e, ed) = (obs.e, obs.ed);
        let lam = self.scaled_lambda();
        let s = ed + lam.component_mul(&e);
        let g = &self.gains;
        for j in 0..3 {
            let k = g.k[j] * self.alpha[j];
            let switching = match &self.surface {
                Some(surface) => k * surface.eval(lam[j] * e[j] / g.phi[j], ed[j] / g.phi[j]),
                None => -k * (s[j] / g.phi[j]).clamp(-1.0, 1.0),
            };
            let estimate = if g.adaptation {
                let approx = &mut self.approximators[j];
                let mut zeta = [(0usize, 0.0f64); 4];
                let n = approx.basis(e[j] / g.error_scale[j], ed[j] / g.rate_scale[j], &mut zeta);
                let f = approx.estimate(&zeta[..n]);
                let s_learn = dead_zone(s[j], g.dead_zone[j]);
                approx.adapt(&zeta[..n], s_learn, g.gamma[j], g.leakage, g.theta_max, self.dt_s);
                f
            } else {
                0.0
            };
            self.last_estimate[j] = estimate;
            tau[j] += switching - estimate;
        }
        self.last_s = s;
        tau
    }
}
