//! One controller per environment of a batch, acting on a contiguous N × OBS_DIM observation
//! buffer (the Python `predict` path and the `residual` action mode).
//!
//! Controllers are independent, so the results do not depend on the thread count. A call
//! allocates nothing: the dedicated thread pool for a given `threads > 1` is built on the first
//! call with that count and reused.

use env_core::batch::{check_threads, thread_pool, BatchError};
use env_core::error::ConfigError;
use env_core::observation::{decode, ObservationScales, OBS_DIM};
use env_core::params::PlantParams;
use rayon::prelude::*;

use crate::action::torque_to_action;
use crate::any_controller::AnyController;
use crate::controller::Controller;
use crate::spec::ControllerSpec;

/// Environments per rayon task (below this, threading costs more than it saves).
const MIN_CHUNK: usize = 64;

/// N controllers built from one spec.
#[derive(Debug)]
pub struct ControllerBatch {
    controllers: Vec<AnyController>,
    spec: ControllerSpec,
    torque_limit: [f64; 3],
    pool: Option<(usize, rayon::ThreadPool)>,
}

impl ControllerBatch {
    /// `n` controllers of `spec` for control period `dt_s` with the nominal model `nominal`.
    pub fn new(
        spec: &ControllerSpec,
        nominal: &PlantParams,
        dt_s: f64,
        n: usize,
    ) -> Result<Self, ConfigError> {
        // An empty batch builds one anyway, so an invalid spec or model is always reported.
        if n == 0 {
            spec.build(nominal, dt_s)?;
        }
        let controllers = (0..n).map(|_| spec.build(nominal, dt_s)).collect::<Result<Vec<_>, _>>()?;
        Ok(Self { controllers, spec: spec.clone(), torque_limit: nominal.torque_limit_nm, pool: None })
    }

    /// Number of controllers.
    pub fn len(&self) -> usize {
        self.controllers.len()
    }

    /// True when the batch is empty.
    pub fn is_empty(&self) -> bool {
        self.controllers.is_empty()
    }

    /// The spec the controllers were built from.
    pub fn spec(&self) -> &ControllerSpec {
        &self.spec
    }

    /// The nominal torque limit τ_max used by [`act_normalized`](Self::act_normalized), N·m.
    pub fn torque_limit(&self) -> [f64; 3] {
        self.torque_limit
    }

    /// Resets every controller.
    pub fn reset_all(&mut self) {
        self.controllers.iter_mut().for_each(|c| c.reset());
    }

    /// Resets controller `i`. Panics if `i >= len()`.
    pub fn reset(&mut self, i: usize) {
        self.controllers[i].reset();
    }

    /// Torques (N×3, N·m) for observations `obs` (N×[`OBS_DIM`]) de-scaled with `scales`.
    /// Controller i is reset first where `episode_start[i]`. `threads`: 1 = calling thread,
    /// 0 = rayon's global pool, 1 < k <= [`MAX_THREADS`](env_core::batch::MAX_THREADS) = a
    /// dedicated pool of k threads, built on the first call with k (batches of at most 64
    /// controllers always run on the calling thread: splitting them costs more than it saves).
    /// A larger `threads` is [`BatchError::Threads`]; a pool the system cannot start is
    /// [`BatchError::ThreadPool`].
    pub fn act(
        &mut self,
        obs: &[f32],
        scales: &ObservationScales,
        episode_start: Option<&[bool]>,
        torque_out: &mut [f64],
        threads: usize,
    ) -> Result<(), BatchError> {
        self.check(obs, episode_start, torque_out.len())?;
        self.run(obs, episode_start, torque_out, threads, |c, row, out| {
            let tau = c.act(&decode(row, scales));
            out.copy_from_slice(tau.as_slice());
        })
    }

    /// Normalized actions a = clamp(τ/τ_max, −1, 1) as f32 (N×3): what `predict` returns, see
    /// [`torque_to_action`].
    pub fn act_normalized(
        &mut self,
        obs: &[f32],
        scales: &ObservationScales,
        episode_start: Option<&[bool]>,
        actions_out: &mut [f32],
        threads: usize,
    ) -> Result<(), BatchError> {
        self.check(obs, episode_start, actions_out.len())?;
        let limit = self.torque_limit;
        self.run(obs, episode_start, actions_out, threads, |c, row, out| {
            out.copy_from_slice(&torque_to_action(&c.act(&decode(row, scales)), &limit));
        })
    }

    fn check(&self, obs: &[f32], episode_start: Option<&[bool]>, out_len: usize) -> Result<(), BatchError> {
        let n = self.controllers.len();
        if obs.len() != n * OBS_DIM {
            return Err(BatchError::Shape { name: "obs", expected: n * OBS_DIM, got: obs.len() });
        }
        if let Some(starts) = episode_start {
            if starts.len() != n {
                return Err(BatchError::Shape { name: "episode_start", expected: n, got: starts.len() });
            }
        }
        if out_len != 3 * n {
            return Err(BatchError::Shape { name: "out", expected: 3 * n, got: out_len });
        }
        Ok(())
    }

    fn run<T: Send>(
        &mut self,
        obs: &[f32],
        episode_start: Option<&[bool]>,
        out: &mut [T],
        threads: usize,
        f: impl Fn(&mut AnyController, &[f32], &mut [T]) + Sync,
    ) -> Result<(), BatchError> {
        check_threads(threads)?;
        let work = |(i, (c, out)): (usize, (&mut AnyController, &mut [T]))| {
            if episode_start.is_some_and(|s| s[i]) {
                c.reset();
            }
            f(c, &obs[i * OBS_DIM..(i + 1) * OBS_DIM], out);
        };
        let n = self.controllers.len();
        if threads == 1 || n <= MIN_CHUNK {
            self.controllers.iter_mut().zip(out.chunks_exact_mut(3)).enumerate().for_each(work);
            return Ok(());
        }
        let controllers = &mut self.controllers;
        let mut par = move || {
            controllers
                .par_iter_mut()
                .zip(out.par_chunks_exact_mut(3))
                .enumerate()
                .with_min_len(MIN_CHUNK)
                .for_each(work)
        };
        if threads == 0 {
            par();
            return Ok(());
        }
        // Reuse the pool built for this thread count, else build one (threads > 1 here).
        let pool = match self.pool.take() {
            Some((k, pool)) if k == threads => Some(pool),
            _ => thread_pool(threads)?,
        };
        match pool {
            Some(pool) => {
                pool.install(par);
                self.pool = Some((threads, pool));
            }
            None => par(),
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use env_core::observation::encode;
    use env_core::trajectory::Reference;
    use env_core::Vec3;

    fn observations(n: usize) -> Vec<f32> {
        let scales = ObservationScales::default();
        let mut obs = vec![0.0f32; n * OBS_DIM];
        for (i, row) in obs.chunks_exact_mut(OBS_DIM).enumerate() {
            let x = i as f64 * 1e-3;
            let r = Reference {
                q: Vec3::new(0.1, -0.2, 0.3),
                qd: Vec3::new(0.5, 0.0, -0.5),
                qdd: Vec3::new(5.0, 1.0, 0.0),
            };
            let mut buf = [0.0f32; OBS_DIM];
            encode(
                &mut buf,
                &scales,
                &(r.q + Vec3::repeat(x)),
                &(r.qd - Vec3::repeat(x)),
                &r,
                &Vec3::zeros(),
            );
            row.copy_from_slice(&buf);
        }
        obs
    }

    #[test]
    fn threads_do_not_change_results_and_resets_apply() {
        let spec = ControllerSpec::preset("aflsmc").unwrap();
        let n = 200;
        let obs = observations(n);
        let scales = ObservationScales::default();
        let mut outs = Vec::new();
        for threads in [1, 2, 0] {
            let mut batch = ControllerBatch::new(&spec, &PlantParams::NOMINAL, 1e-3, n).unwrap();
            let mut tau = vec![0.0; 3 * n];
            for _ in 0..50 {
                batch.act(&obs, &scales, None, &mut tau, threads).unwrap();
            }
            outs.push(tau);
        }
        assert_eq!(outs[0], outs[1]);
        assert_eq!(outs[0], outs[2]);

        // A reset controller behaves like a fresh one.
        let mut batch = ControllerBatch::new(&spec, &PlantParams::NOMINAL, 1e-3, n).unwrap();
        let mut tau = vec![0.0; 3 * n];
        for _ in 0..50 {
            batch.act(&obs, &scales, None, &mut tau, 1).unwrap();
        }
        let mut starts = vec![false; n];
        starts[7] = true;
        batch.act(&obs, &scales, Some(&starts), &mut tau, 2).unwrap();
        let mut fresh = ControllerBatch::new(&spec, &PlantParams::NOMINAL, 1e-3, n).unwrap();
        let mut tau_fresh = vec![0.0; 3 * n];
        fresh.act(&obs, &scales, None, &mut tau_fresh, 1).unwrap();
        assert_eq!(tau[21..24], tau_fresh[21..24]);
        assert_ne!(tau[24..27], tau_fresh[24..27]);

        let mut actions = vec![0.0f32; 3 * n];
        batch.act_normalized(&obs, &scales, None, &mut actions, 1).unwrap();
        assert!(actions.iter().all(|a| (-1.0..=1.0).contains(a)));
        let err = batch.act(&obs[1..], &scales, None, &mut tau, 1).unwrap_err();
        assert!(matches!(err, BatchError::Shape { name: "obs", .. }));
        let err = batch.act(&obs, &scales, Some(&starts[1..]), &mut tau, 1).unwrap_err();
        assert!(matches!(err, BatchError::Shape { name: "episode_start", .. }));
    }
}
