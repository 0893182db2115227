//! The observation decoder of the closed loops: [`env_core::observation::decode`], minus the
//! angles the controller does not read.
//!
//! Recovering γ from its (sin, cos) pair takes an `atan2` for the measured angles q and another for
//! the reference angles q_d; in a closed loop of PID (which reads neither) they are about 7 % of the
//! step, and no reference law reads q_d (only the estimators do). [`decode_needed`] computes every
//! other field as `decode` does (both are [`env_core::observation::decode_angles_if`]; the bits are
//! tested against `decode`) and leaves an angle vector that is not needed NaN, so that a law
//! reading a field it did not declare gives a NaN torque (and a `non_finite` episode) instead of a
//! silently wrong one.

use env_core::observation::{decode_angles_if, DecodedObservation, ObservationScales};

/// Which angle vectors of the observation a law reads ([`crate::Controller::needs`]); the other
/// fields of [`DecodedObservation`] are always decoded.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ObservationNeeds {
    /// The measured angles q (γ by atan2).
    pub q: bool,
    /// The reference angles q_d (γ by atan2).
    pub q_ref: bool,
}

impl ObservationNeeds {
    /// Every field (what [`env_core::observation::decode`] gives).
    pub const ALL: Self = Self { q: true, q_ref: true };
    /// Every field but the reference angles q_d.
    pub const NO_REFERENCE_ANGLES: Self = Self { q: true, q_ref: false };
    /// Neither angle vector: the errors, rates, reference rates and accelerations, previous action.
    pub const NO_ANGLES: Self = Self { q: false, q_ref: false };
}

/// [`env_core::observation::decode`] of `obs` with the angle vectors that `needs` leaves out set to
/// NaN; every decoded field has `decode`'s bits. Reads the first
/// [`OBS_DIM`](env_core::observation::OBS_DIM) values of `obs` and panics if there are fewer.
#[inline]
pub fn decode_needed(obs: &[f32], scales: &ObservationScales, needs: ObservationNeeds) -> DecodedObservation {
    decode_angles_if(obs, scales, needs.q, needs.q_ref)
}

#[cfg(test)]
mod tests {
    use env_core::fingerprint::XorShift;
    use env_core::observation::{decode, OBS_DIM};
    use env_core::Vec3;

    use super::*;

    fn bits(v: &Vec3) -> [u64; 3] {
        [v.x.to_bits(), v.y.to_bits(), v.z.to_bits()]
    }

    /// Every field `needs` keeps has `decode`'s bits (NaN, infinities, signed zeros included);
    /// the others are NaN.
    #[test]
    fn decoded_fields_are_decodes_bits() {
        let mut rng = XorShift(0x9e37_79b9_7f4a_7c15);
        let scales = ObservationScales::default();
        let specials = [f32::NAN, f32::INFINITY, f32::NEG_INFINITY, -0.0, 0.0, f32::MIN_POSITIVE];
        for k in 0..2000 {
            let obs: [f32; OBS_DIM] = std::array::from_fn(|i| {
                if k % 5 == 0 && i % 4 == k % 4 {
                    specials[(i + k) % specials.len()]
                } else {
                    (4.0 * rng.next_f64() - 2.0) as f32
                }
            });
            let full = decode(&obs, &scales);
            for needs in
                [ObservationNeeds::ALL, ObservationNeeds::NO_REFERENCE_ANGLES, ObservationNeeds::NO_ANGLES]
            {
                let d = decode_needed(&obs, &scales, needs);
                let same = |a: &Vec3, b: &Vec3| bits(a) == bits(b);
                assert!(same(&d.e, &full.e) && same(&d.ed, &full.ed) && same(&d.qd, &full.qd), "{k}");
                assert!(same(&d.qd_ref, &full.qd_ref) && same(&d.qdd_ref, &full.qdd_ref), "{k}");
                assert!(same(&d.prev_action, &full.prev_action), "{k}");
                for (needed, got, want) in [(needs.q, &d.q, &full.q), (needs.q_ref, &d.q_ref, &full.q_ref)] {
                    if needed {
                        assert!(same(got, want), "{k}: {got} vs {want}");
                    } else {
                        assert!(got.iter().all(|x| x.is_nan()), "{k}: {got}");
                    }
                }
            }
        }
    }
}
