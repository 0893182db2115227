//! The torque → normalized action map shared by every closed loop (the Rust evaluation, the
//! Python `predict` path and the residual mode), and its inverse for stepping.

use env_core::Vec3;

/// The normalized action of a torque command: a_i = clamp(τ_i/τ_max,i, −1, 1), rounded to f32
/// (the Gymnasium action dtype). A NaN torque gives a NaN action.
///
/// This is *the* map of every reference-controller closed loop: the Rust evaluation steps the
/// environment with `f64::from(a_i)`, exactly what the environment receives from a float32
/// Gymnasium/stable-baselines3 `predict` action, so both paths give bit-identical episodes.
#[inline]
pub fn torque_to_action(tau: &Vec3, tau_max: &[f64; 3]) -> [f32; 3] {
    std::array::from_fn(|i| (tau[i] / tau_max[i]).clamp(-1.0, 1.0) as f32)
}

/// The f32 action as the f64 vector the environment is stepped with.
#[inline]
pub fn action_to_vec(a: &[f32; 3]) -> Vec3 {
    Vec3::new(f64::from(a[0]), f64::from(a[1]), f64::from(a[2]))
}

/// The torque an f32 action commands, N·m: f64(a_i)·τ_max,i (the residual mode's controller
/// torque, [`crate::residual`]).
#[inline]
pub fn action_to_torque(a: &[f32], tau_max: &[f64; 3]) -> Vec3 {
    Vec3::from_fn(|i, _| f64::from(a[i]) * tau_max[i])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn action_is_clamped_and_f32() {
        let a = torque_to_action(&Vec3::new(3.0, -0.3, -9.0), &[1.5; 3]);
        assert_eq!(a, [1.0, -0.2f32, -1.0]);
        assert_eq!(action_to_vec(&a), Vec3::new(1.0, f64::from(-0.2f32), -1.0));
        assert_eq!(action_to_torque(&a, &[1.5, 2.0, 0.5]), Vec3::new(1.5, f64::from(-0.2f32) * 2.0, -0.5));
    }
}
