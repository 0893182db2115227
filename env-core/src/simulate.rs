//! Open-loop simulation of the plant under a commanded torque sequence, with ablation switches.
//!
//! Each torque row is held for one control period (zero-order hold), saturated at ±τ_max and
//! integrated by [`plant::advance`](crate::plant::advance), the same RK4 step the environments
//! take. The switches of [`SimulateOptions`] remove parts of the true-plant model, so that a test
//! or a notebook can isolate one effect (energy conservation without friction, the saturation's
//! effect, the unbalance, the actuator's gain error and lag). This is `spherical_gym.plant.simulate`
//! in Python.

use crate::error::ConfigError;
use crate::params::PlantParams;
use crate::plant::{advance, saturate, PlantState};
use crate::Vec3;

/// How [`simulate`] integrates and which parts of the plant model it keeps.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SimulateOptions {
    /// Control period, s, in (0, 1]: each torque row is held for one period.
    pub dt_s: f64,
    /// Least RK4 substeps per period, in [1, 1000] (more are taken where the plant is stiff, see
    /// [`plant::substeps_for`](crate::plant::substeps_for)).
    pub substeps: u32,
    /// Keep the viscous and Coulomb friction (off: both zero).
    pub friction: bool,
    /// Saturate the commands at ±τ_max (off: applied as given).
    pub saturation: bool,
    /// Keep the unbalance torque (off: a balanced rotor).
    pub unbalance: bool,
    /// Keep the actuator's torque-gain error and current-loop lag (off: gain 1, no lag).
    pub actuator: bool,
}

impl SimulateOptions {
    /// Most RK4 substeps per period a caller may ask for.
    pub const MAX_SUBSTEPS: u32 = 1000;

    /// The full model at control period `dt_s` with one substep per period.
    pub fn new(dt_s: f64) -> Self {
        Self { dt_s, substeps: 1, friction: true, saturation: true, unbalance: true, actuator: true }
    }

    /// Checks `dt_s` and `substeps`; the error names the field.
    pub fn validate(&self) -> Result<(), ConfigError> {
        if !(self.dt_s.is_finite() && self.dt_s > 0.0 && self.dt_s <= 1.0) {
            return Err(ConfigError::new("dt_s", self.dt_s, "finite, in (0, 1] s"));
        }
        if !(1..=Self::MAX_SUBSTEPS).contains(&self.substeps) {
            return Err(ConfigError::new(
                "substeps",
                self.substeps,
                format!("an integer in [1, {}]", Self::MAX_SUBSTEPS),
            ));
        }
        Ok(())
    }

    /// `params` with the switched-off parts removed.
    pub fn plant(&self, params: &PlantParams) -> PlantParams {
        let mut p = *params;
        if !self.friction {
            p.viscous_nms_per_rad = [0.0; 3];
            p.coulomb_nm = [0.0; 3];
        }
        if !self.unbalance {
            p.unbalance_nm = 0.0;
        }
        if !self.actuator {
            p.torque_gain = [1.0; 3];
            p.actuator_lag_s = 0.0;
        }
        p
    }
}

/// The states along a simulated trajectory, row k after k periods (row 0 the initial state).
#[derive(Clone, Debug, PartialEq)]
pub struct Simulation {
    /// Angles q, rad, (T + 1) × 3 row-major.
    pub q: Vec<f64>,
    /// Rates q̇, rad/s, (T + 1) × 3 row-major.
    pub qd: Vec<f64>,
}

impl Simulation {
    /// Number of rows, T + 1.
    pub fn len(&self) -> usize {
        self.q.len() / 3
    }

    /// Never true: row 0, the initial state, is always there.
    pub fn is_empty(&self) -> bool {
        self.q.is_empty()
    }
}

/// Simulates the plant `params` open loop from (q0, q̇0) under the commanded torques
/// `torques_nm` (T × 3 row-major, N·m) and an optional external torque `disturbance_nm` (T × 3,
/// held like the commands).
///
/// Fails (naming the field) on invalid `options` or `params`, on a `torques_nm` length that is
/// not a multiple of 3 and on a `disturbance_nm` of another length than `torques_nm`.
pub fn simulate(
    params: &PlantParams,
    q0: &Vec3,
    qd0: &Vec3,
    torques_nm: &[f64],
    disturbance_nm: Option<&[f64]>,
    options: &SimulateOptions,
) -> Result<Simulation, ConfigError> {
    options.validate()?;
    params.validate().map_err(|e| e.within("params"))?;
    if !torques_nm.chunks_exact(3).remainder().is_empty() {
        return Err(ConfigError::new("torques", format!("{} values", torques_nm.len()), "T × 3 values"));
    }
    let steps = torques_nm.len() / 3;
    if let Some(d) = disturbance_nm.filter(|d| d.len() != torques_nm.len()) {
        return Err(ConfigError::new(
            "disturbance",
            format!("{} values", d.len()),
            format!("{steps} × 3 values, as many as the torques"),
        ));
    }
    let plant = options.plant(params);
    let mut state = PlantState::at(*q0, *qd0);
    let mut q = Vec::with_capacity(3 * (steps + 1));
    let mut qd = Vec::with_capacity(3 * (steps + 1));
    q.extend_from_slice(q0.as_slice());
    qd.extend_from_slice(qd0.as_slice());
    for k in 0..steps {
        let cmd = Vec3::from_column_slice(&torques_nm[3 * k..3 * k + 3]);
        let applied = if options.saturation { saturate(&cmd, &plant) } else { cmd };
        let d = disturbance_nm.map_or(Vec3::zeros(), |d| Vec3::from_column_slice(&d[3 * k..3 * k + 3]));
        advance(&mut state, &applied, &d, &plant, options.dt_s, options.substeps);
        q.extend_from_slice(state.q.as_slice());
        qd.extend_from_slice(state.qd.as_slice());
    }
    Ok(Simulation { q, qd })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dynamics::kinetic_energy;

    fn row(v: &[f64], k: usize) -> Vec3 {
        Vec3::from_column_slice(&v[3 * k..3 * k + 3])
    }

    #[test]
    fn options_and_shapes_are_checked() {
        let p = PlantParams::NOMINAL;
        let z = Vec3::zeros();
        let run = |o: &SimulateOptions, t: &[f64], d: Option<&[f64]>| simulate(&p, &z, &z, t, d, o);
        let ok = SimulateOptions::new(1e-3);
        for dt in [0.0, -1e-3, 1.5, f64::NAN] {
            assert_eq!(run(&SimulateOptions { dt_s: dt, ..ok }, &[0.0; 3], None).unwrap_err().field, "dt_s");
        }
        for n in [0, 1001] {
            assert_eq!(
                run(&SimulateOptions { substeps: n, ..ok }, &[0.0; 3], None).unwrap_err().field,
                "substeps"
            );
        }
        assert_eq!(run(&ok, &[0.0; 4], None).unwrap_err().field, "torques");
        assert_eq!(run(&ok, &[0.0; 6], Some(&[0.0; 3])).unwrap_err().field, "disturbance");
        let bad = PlantParams { actuator_lag_s: -1.0, ..p };
        let e = simulate(&bad, &z, &z, &[0.0; 3], None, &ok).unwrap_err();
        assert_eq!(e.field, "params.actuator_lag_s");
        let empty = run(&ok, &[], None).unwrap();
        assert_eq!((empty.len(), empty.q.as_slice()), (1, [0.0; 3].as_slice()));
    }

    /// Without friction and unbalance, zero torque conserves the kinetic energy (RK4 drift only);
    /// with friction it decays. Saturation clips a large command to τ_max.
    #[test]
    fn ablations_remove_their_part_of_the_model() {
        let p = PlantParams::NOMINAL;
        let (q0, qd0) = (Vec3::new(0.1, -0.2, 0.3), Vec3::new(1.0, -0.5, 2.0));
        let zero = vec![0.0; 3 * 1000];
        let free = SimulateOptions { friction: false, unbalance: false, ..SimulateOptions::new(1e-3) };
        let energy = |s: &Simulation, k: usize| kinetic_energy(&row(&s.q, k), &row(&s.qd, k), &p.inertia);
        let sim = simulate(&p, &q0, &qd0, &zero, None, &free).unwrap();
        assert_eq!(sim.len(), 1001);
        assert!((energy(&sim, 1000) / energy(&sim, 0) - 1.0).abs() < 1e-9);
        let damped = simulate(&p, &q0, &qd0, &zero, None, &SimulateOptions::new(1e-3)).unwrap();
        assert!(energy(&damped, 1000) < 0.99 * energy(&damped, 0));

        let push = vec![10.0; 3 * 10];
        let sat = simulate(&p, &Vec3::zeros(), &Vec3::zeros(), &push, None, &free).unwrap();
        let unsat = SimulateOptions { saturation: false, ..free };
        let raw = simulate(&p, &Vec3::zeros(), &Vec3::zeros(), &push, None, &unsat).unwrap();
        let limited = vec![p.torque_limit_nm[0]; 3 * 10];
        assert_eq!(sat, simulate(&p, &Vec3::zeros(), &Vec3::zeros(), &limited, None, &unsat).unwrap());
        assert!(row(&raw.qd, 10).x > 5.0 * row(&sat.qd, 10).x);

        let lagged = PlantParams { actuator_lag_s: 0.02, torque_gain: [0.8; 3], ..p };
        let plant = SimulateOptions { actuator: false, ..free }.plant(&lagged);
        assert_eq!((plant.actuator_lag_s, plant.torque_gain), (0.0, [1.0; 3]));
    }
}
