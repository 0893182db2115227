//! The residual action mode: an environment whose torque command adds a built-in reference
//! controller's torque to the agent's scaled action,
//!
//! ```text
//! τ_cmd = offset + τ_ctrl + s·a·τ_max      (then saturated at ±τ_max by the environment)
//! ```
//!
//! with a ∈ [−1, 1]³ the agent's normalized action, s ∈ (0, 1] the action scale (the reward and
//! the observation's previous action see s·a) and τ_ctrl the controller's command for the current
//! observation, clamped and rounded exactly like the closed loop's action:
//! τ_ctrl,i = f64(f32(clamp(τ_i/τ_max,i, −1, 1)))·τ_max,i ([`torque_to_action`] then
//! [`action_to_torque`], τ_max the nominal limit). The controller is reset at the first step of
//! every episode. With a zero action a residual environment is therefore step for step the
//! controller's own closed loop ([`crate::closed_loop`]).
//!
//! [`ResidualEnv`] wraps one [`Env`], [`ResidualBatch`] a [`BatchEnv`] (one controller per
//! environment, a [`ControllerBatch`]). Without a controller both are the plain torque mode with
//! the action scaled by s (s = 1: exactly the wrapped environment). These are what the Python
//! `Env` and `BatchEnv` step.

use env_core::batch::{ActionRows, AutoresetMode, BatchEnv, BatchError, StepBuffers};
use env_core::env::{Env, EpisodeOver, StepOutcome};
use env_core::error::ConfigError;
use env_core::observation::OBS_DIM;
use env_core::Vec3;

use crate::action::{action_to_torque, torque_to_action};
use crate::any_controller::AnyController;
use crate::batch::ControllerBatch;
use crate::controller::Controller;
use crate::decode::decode_needed;
use crate::spec::ControllerSpec;

/// Checks an action scale s: finite, in (0, 1].
pub fn check_action_scale(action_scale: f64) -> Result<(), ConfigError> {
    if action_scale.is_finite() && action_scale > 0.0 && action_scale <= 1.0 {
        Ok(())
    } else {
        Err(ConfigError::new("action_scale", action_scale, "finite, in (0, 1]"))
    }
}

/// One environment in the residual action mode (see the [module docs](self)).
///
/// `Clone` copies everything, the controller's internal state included: the copy continues
/// exactly where the original is.
#[derive(Clone, Debug)]
pub struct ResidualEnv {
    env: Env,
    action_scale: f64,
    residual: Option<(ControllerSpec, AnyController)>,
}

impl ResidualEnv {
    /// Wraps `env` with action scale `action_scale` (s ∈ (0, 1]) and, with `spec`, its
    /// controller built for the environment's nominal model and control period.
    pub fn new(env: Env, action_scale: f64, spec: Option<&ControllerSpec>) -> Result<Self, ConfigError> {
        check_action_scale(action_scale)?;
        let config = env.config();
        let residual = match spec {
            Some(spec) => Some((spec.clone(), spec.build(&config.scenario.nominal, config.dt_s)?)),
            None => None,
        };
        Ok(Self { env, action_scale, residual })
    }

    /// The wrapped environment.
    pub fn env(&self) -> &Env {
        &self.env
    }

    /// The action scale s.
    pub fn action_scale(&self) -> f64 {
        self.action_scale
    }

    /// The controller's spec, if there is a controller.
    pub fn spec(&self) -> Option<&ControllerSpec> {
        self.residual.as_ref().map(|(spec, _)| spec)
    }

    /// The controller, if there is one.
    pub fn controller(&self) -> Option<&AnyController> {
        self.residual.as_ref().map(|(_, c)| c)
    }

    /// Starts a new episode ([`Env::reset`]); the controller is reset at its first step.
    pub fn reset(&mut self, seed: Option<u64>) -> &[f32; OBS_DIM] {
        self.env.reset(seed)
    }

    /// One control period with normalized action `action` (expected in [−1, 1]³) and an extra
    /// torque `offset_nm` (N·m): τ_cmd = offset + τ_ctrl + s·a·τ_max.
    pub fn step(&mut self, action: &Vec3, offset_nm: &Vec3) -> Result<StepOutcome, EpisodeOver> {
        if self.env.is_done() {
            return Err(EpisodeOver);
        }
        let scaled = action * self.action_scale;
        let mut offset = *offset_nm;
        if let Some((_, controller)) = &mut self.residual {
            let config = self.env.config();
            if self.env.step_index() == 0 {
                controller.reset();
            }
            let obs = decode_needed(self.env.observation(), &config.observation, controller.needs());
            let tau = controller.act(&obs);
            let tau_max = &config.scenario.nominal.torque_limit_nm;
            offset += action_to_torque(&torque_to_action(&tau, tau_max), tau_max);
        }
        self.env.step(&scaled, &offset)
    }
}

/// The controllers of a [`ResidualBatch`] and their buffers (allocated once).
#[derive(Debug)]
struct BatchResidual {
    controllers: ControllerBatch,
    /// Observations, N × [`OBS_DIM`].
    obs: Vec<f32>,
    /// Episode-start flags (controller i is reset first where set), N.
    starts: Vec<bool>,
    /// The controllers' normalized actions, N × 3.
    actions: Vec<f32>,
    /// The torque offsets the batch is stepped with, N × 3, N·m.
    offsets: Vec<f64>,
}

/// A batch of environments in the residual action mode (see the [module docs](self)): controller
/// i acts on environment i. Stepping allocates nothing; the controllers act on the batch's
/// threads.
#[derive(Debug)]
pub struct ResidualBatch {
    batch: BatchEnv,
    action_scale: f64,
    /// s·a, N × 3 (empty when s = 1: the actions are passed through).
    scaled: Vec<f64>,
    residual: Option<BatchResidual>,
}

impl ResidualBatch {
    /// Wraps `batch` with action scale `action_scale` (s ∈ (0, 1]) and, with `spec`, one
    /// controller per environment built for the nominal model and control period.
    pub fn new(
        batch: BatchEnv,
        action_scale: f64,
        spec: Option<&ControllerSpec>,
    ) -> Result<Self, ConfigError> {
        check_action_scale(action_scale)?;
        let n = batch.len();
        let residual = match spec {
            Some(spec) => {
                let config = batch.env(0).config();
                Some(BatchResidual {
                    controllers: ControllerBatch::new(spec, &config.scenario.nominal, config.dt_s, n)?,
                    obs: vec![0.0; n * OBS_DIM],
                    starts: vec![false; n],
                    actions: vec![0.0; 3 * n],
                    offsets: vec![0.0; 3 * n],
                })
            }
            None => None,
        };
        let scaled = if action_scale == 1.0 { Vec::new() } else { vec![0.0; 3 * n] };
        Ok(Self { batch, action_scale, scaled, residual })
    }

    /// The wrapped batch (observations, outcomes, final observations and metrics).
    pub fn batch(&self) -> &BatchEnv {
        &self.batch
    }

    /// The wrapped batch, mutably (resets).
    pub fn batch_mut(&mut self) -> &mut BatchEnv {
        &mut self.batch
    }

    /// The action scale s.
    pub fn action_scale(&self) -> f64 {
        self.action_scale
    }

    /// The controllers' spec, if there are controllers.
    pub fn spec(&self) -> Option<&ControllerSpec> {
        self.residual.as_ref().map(|r| r.controllers.spec())
    }

    /// Steps every environment with normalized `actions` (N × 3, expected in [−1, 1]) and
    /// optional torque offsets (N × 3, N·m), as [`BatchEnv::step`] with
    /// τ_cmd = offset + τ_ctrl + s·a·τ_max.
    ///
    /// With autoreset disabled and controllers, an environment whose episode is over is reported
    /// ([`BatchError::EpisodeOver`]) before any controller acts, so their states are untouched.
    pub fn step(&mut self, actions: &[f64], offsets: Option<&[f64]>) -> Result<(), BatchError> {
        self.step_with(ActionRows::f64(actions), offsets, None)
    }

    /// [`ResidualBatch::step`], with each environment reading its row of `actions` (float32 or
    /// float64) and writing its rows of `out` in place ([`BatchEnv::step_into`]).
    pub fn step_into(
        &mut self,
        actions: ActionRows<'_>,
        offsets: Option<&[f64]>,
        out: StepBuffers<'_>,
    ) -> Result<(), BatchError> {
        self.step_with(actions, offsets, Some(out))
    }

    fn step_with(
        &mut self,
        actions: ActionRows<'_>,
        offsets: Option<&[f64]>,
        out: Option<StepBuffers<'_>>,
    ) -> Result<(), BatchError> {
        let step = |batch: &mut BatchEnv, actions: ActionRows<'_>, offsets: Option<&[f64]>, out| match out {
            Some(out) => batch.step_into(actions, offsets, out),
            None => batch.step_rows(actions, offsets),
        };
        self.batch.check_inputs(actions, offsets)?;
        let n = self.batch.len();
        let actions = if self.scaled.is_empty() {
            actions
        } else {
            for (i, s) in self.scaled.chunks_exact_mut(3).enumerate() {
                let a = actions.row(i);
                for k in 0..3 {
                    s[k] = a[k] * self.action_scale;
                }
            }
            ActionRows::f64(&self.scaled)
        };
        let Some(r) = &mut self.residual else {
            return step(&mut self.batch, actions, offsets, out);
        };
        let batch = &mut self.batch;
        if batch.autoreset_mode() == AutoresetMode::Disabled {
            if let Some(index) = (0..n).find(|&i| batch.env(i).is_done()) {
                return Err(BatchError::EpisodeOver { index });
            }
        }
        match offsets {
            Some(o) => r.offsets.copy_from_slice(o),
            None => r.offsets.fill(0.0),
        }
        batch.write_observations(&mut r.obs)?;
        for (i, start) in r.starts.iter_mut().enumerate() {
            *start = batch.env(i).step_index() == 0;
        }
        let config = batch.env(0).config();
        r.controllers.act_normalized(
            &r.obs,
            &config.observation,
            Some(&r.starts),
            &mut r.actions,
            batch.threads(),
        )?;
        let tau_max = r.controllers.torque_limit();
        for (o, a) in r.offsets.chunks_exact_mut(3).zip(r.actions.chunks_exact(3)) {
            let tau = action_to_torque(a, &tau_max);
            for i in 0..3 {
                o[i] += tau[i];
            }
        }
        step(batch, actions, Some(&r.offsets), out)
    }
}

#[cfg(test)]
mod tests {
    use std::sync::Arc;

    use env_core::config::EnvConfig;

    use super::*;
    use crate::smc::SmcGains;

    fn config(horizon_steps: u32) -> Arc<EnvConfig> {
        let mut c = EnvConfig::preset("disturbed").unwrap();
        c.horizon_steps = horizon_steps;
        Arc::new(c)
    }

    fn spec(name: &str) -> ControllerSpec {
        ControllerSpec::preset(name).unwrap()
    }

    #[test]
    fn the_action_scale_is_checked() {
        let env = || Env::new(config(10), 0);
        for bad in [0.0, -0.5, 1.5, f64::NAN, f64::INFINITY] {
            let e = ResidualEnv::new(env(), bad, None).unwrap_err();
            assert_eq!(e.field, "action_scale");
            assert!(e.allowed.contains("(0, 1]"), "{e}");
        }
        assert!(ResidualEnv::new(env(), 1.0, Some(&spec("pid"))).is_ok());
        let bad = ControllerSpec::Smc(SmcGains { lambda: [30.0, 30.0, -1.0], ..SmcGains::default() });
        assert_eq!(ResidualEnv::new(env(), 0.5, Some(&bad)).unwrap_err().field, "lambda[2]");
        let batch = BatchEnv::new(config(10), 2, 0, AutoresetMode::NextStep, 1).unwrap();
        assert_eq!(ResidualBatch::new(batch, 0.5, Some(&bad)).unwrap_err().field, "lambda[2]");
        let batch = BatchEnv::new(config(10), 2, 0, AutoresetMode::NextStep, 1).unwrap();
        assert_eq!(ResidualBatch::new(batch, 2.0, None).unwrap_err().field, "action_scale");
    }

    /// Without a controller and with s = 1 the wrapper is the environment itself.
    #[test]
    fn without_a_controller_it_is_the_scaled_environment() {
        let mut plain = Env::new(config(50), 3);
        let mut wrapped = ResidualEnv::new(Env::new(config(50), 3), 1.0, None).unwrap();
        let mut half = ResidualEnv::new(Env::new(config(50), 3), 0.5, None).unwrap();
        let mut reference_half = Env::new(config(50), 3);
        for k in 0..50 {
            let a = Vec3::new(0.3, -0.8, 0.1) * f64::from(k % 3);
            let o = Vec3::new(0.01, 0.0, -0.02);
            assert_eq!(wrapped.step(&a, &o).unwrap(), plain.step(&a, &o).unwrap());
            assert_eq!(half.step(&a, &o).unwrap(), reference_half.step(&(a * 0.5), &o).unwrap());
            assert_eq!(wrapped.env().observation(), plain.observation());
        }
        assert_eq!(wrapped.step(&Vec3::zeros(), &Vec3::zeros()), Err(EpisodeOver));
    }

    /// A batch is its environments stepped one by one (autoreset aside), for any thread count.
    #[test]
    fn a_batch_steps_like_its_environments() {
        let config = config(40);
        let n = 70;
        for threads in [1, 2] {
            let batch = BatchEnv::new(Arc::clone(&config), n, 9, AutoresetMode::Disabled, threads).unwrap();
            let mut batch = ResidualBatch::new(batch, 0.25, Some(&spec("aflsmc"))).unwrap();
            let mut singles: Vec<_> = (0..n)
                .map(|i| {
                    ResidualEnv::new(Env::new(Arc::clone(&config), 9 + i as u64), 0.25, Some(&spec("aflsmc")))
                })
                .collect::<Result<_, _>>()
                .unwrap();
            let actions: Vec<f64> = (0..3 * n).map(|k| ((k * 7) % 11) as f64 / 5.5 - 1.0).collect();
            let offsets: Vec<f64> = (0..3 * n).map(|k| ((k * 3) % 5) as f64 * 0.01).collect();
            for step in 0..40 {
                let with = step % 2 == 0;
                batch.step(&actions, with.then_some(offsets.as_slice())).unwrap();
                for (i, env) in singles.iter_mut().enumerate() {
                    let a = Vec3::from_column_slice(&actions[3 * i..3 * i + 3]);
                    let o = if with {
                        Vec3::from_column_slice(&offsets[3 * i..3 * i + 3])
                    } else {
                        Vec3::zeros()
                    };
                    env.step(&a, &o).unwrap();
                    assert_eq!(
                        batch.batch().env(i).observation(),
                        env.env().observation(),
                        "env {i} step {step}"
                    );
                }
            }
            // Every episode is over now: the next step is refused before any controller acts.
            let err = batch.step(&actions, None).unwrap_err();
            assert_eq!(err, BatchError::EpisodeOver { index: 0 });
            assert!(matches!(
                batch.step(&actions[1..], None),
                Err(BatchError::Shape { name: "actions", .. })
            ));
            assert!(matches!(
                batch.step(&actions, Some(&offsets[3..])),
                Err(BatchError::Shape { name: "offsets", .. })
            ));
        }
    }

    /// A copy of a residual environment mid-episode continues exactly like the original.
    #[test]
    fn a_copy_continues_bit_for_bit() {
        let mut env = ResidualEnv::new(Env::new(config(300), 4), 0.5, Some(&spec("aflsmc"))).unwrap();
        let a = |k: u32| Vec3::new(0.2, -0.1, 0.05) * f64::from(k % 7);
        for k in 0..120 {
            env.step(&a(k), &Vec3::zeros()).unwrap();
        }
        let mut copy = env.clone();
        for k in 120..300 {
            assert_eq!(env.step(&a(k), &Vec3::zeros()).unwrap(), copy.step(&a(k), &Vec3::zeros()).unwrap());
        }
        assert_eq!(env.env().last_episode_metrics(), copy.env().last_episode_metrics());
        assert_eq!(copy.spec(), Some(&spec("aflsmc")));
        assert_eq!(copy.controller().map(AnyController::kind), Some("aflsmc"));
    }
}
