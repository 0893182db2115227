//! The lanes kernel gives the same bits whatever instruction set it is compiled for.
//!
//! The batch runs `plant::advance_lanes` inside `multiversion` clones (AVX-512, AVX2 + FMA,
//! SSE4.1, baseline). Each clone must compute exactly what the `f64` instantiation (the single
//! environment) computes: no fused multiply-add, no instruction-set-dependent approximation. Here
//! the kernel is compiled into functions with those target features enabled and run on random
//! plants (the ones this CPU supports), against the one-lane kernel.

use env_core::dynamics::RotorLanes;
use env_core::lanes::{BatchLanes, Real, V3, WIDTH};
use env_core::plant::{advance_lanes, ParamLanes, PlantLanes};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

type Case = (PlantLanes<BatchLanes>, V3<BatchLanes>, V3<BatchLanes>, ParamLanes<BatchLanes>, BatchLanes);

#[inline(always)]
fn kernel(case: &Case) -> PlantLanes<BatchLanes> {
    let (mut state, tau, dist, params, substeps) = *case;
    advance_lanes(&mut state, &tau, &dist, &params, 1e-3, substeps);
    state
}

fn baseline(case: &Case) -> PlantLanes<BatchLanes> {
    kernel(case)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "sse4.1")]
unsafe fn sse41(case: &Case) -> PlantLanes<BatchLanes> {
    kernel(case)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn avx2_fma(case: &Case) -> PlantLanes<BatchLanes> {
    kernel(case)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx512vl,avx512dq,avx2,fma")]
unsafe fn avx512(case: &Case) -> PlantLanes<BatchLanes> {
    kernel(case)
}

fn random_case(rng: &mut ChaCha8Rng) -> Case {
    let mut lanes = |lo: f64, hi: f64| BatchLanes::from_fn(|_| rng.random_range(lo..hi));
    let state = PlantLanes {
        q: [lanes(-3.0, 3.0), lanes(-1.2, 1.2), lanes(-6.0, 6.0)],
        qd: [lanes(-20.0, 20.0), lanes(-20.0, 20.0), lanes(-60.0, 60.0)],
        actuator_torque: [lanes(-1.5, 1.5), lanes(-1.5, 1.5), lanes(-1.5, 1.5)],
    };
    let tau = [lanes(-1.5, 1.5), lanes(-1.5, 1.5), lanes(-1.5, 1.5)];
    let dist = [lanes(-0.3, 0.3), lanes(-0.3, 0.3), lanes(-0.3, 0.3)];
    let params = ParamLanes {
        rotor: RotorLanes { ixx: lanes(2e-3, 6e-3), iyy: lanes(2e-3, 6e-3), izz: lanes(1e-3, 4e-3) },
        viscous: [lanes(0.0, 5e-3), lanes(0.0, 5e-3), lanes(0.0, 5e-3)],
        coulomb: [lanes(0.0, 0.05), lanes(0.0, 0.05), lanes(0.0, 0.05)],
        inv_coulomb_velocity: lanes(20.0, 200.0),
        torque_gain: [lanes(0.8, 1.2), lanes(0.8, 1.2), lanes(0.8, 1.2)],
        // Lanes with and without lag and unbalance side by side.
        lag: BatchLanes::from_fn(|k| if k % 2 == 0 { 0.0 } else { 1e-3 }),
        unbalance: BatchLanes::from_fn(|k| if k % 4 < 2 { 0.0 } else { 0.03 }),
    };
    let substeps = BatchLanes::from_fn(|k| [1.0, 3.0, 0.0, 2.0, 1.0, 0.0, 4.0, 1.0][k]);
    (state, tau, dist, params, substeps)
}

fn bits(s: &PlantLanes<BatchLanes>) -> Vec<u64> {
    [s.q, s.qd, s.actuator_torque].iter().flatten().flat_map(|v| v.0).map(f64::to_bits).collect()
}

#[test]
fn every_instruction_set_computes_the_one_lane_bits() {
    let mut rng = ChaCha8Rng::seed_from_u64(42);
    let mut checked = 0;
    for _ in 0..2_000 {
        let case = random_case(&mut rng);
        let reference = bits(&baseline(&case));
        // Lane by lane, the one-lane kernel (what a single environment runs).
        let (state, tau, dist, params, substeps) = case;
        for k in 0..WIDTH {
            let lane = |v: &V3<BatchLanes>| [v[0].0[k], v[1].0[k], v[2].0[k]];
            let mut one = PlantLanes {
                q: lane(&state.q),
                qd: lane(&state.qd),
                actuator_torque: lane(&state.actuator_torque),
            };
            let p = ParamLanes {
                rotor: RotorLanes {
                    ixx: params.rotor.ixx.0[k],
                    iyy: params.rotor.iyy.0[k],
                    izz: params.rotor.izz.0[k],
                },
                viscous: lane(&params.viscous),
                coulomb: lane(&params.coulomb),
                inv_coulomb_velocity: params.inv_coulomb_velocity.0[k],
                torque_gain: lane(&params.torque_gain),
                lag: params.lag.0[k],
                unbalance: params.unbalance.0[k],
            };
            advance_lanes(&mut one, &lane(&tau), &lane(&dist), &p, 1e-3, substeps.0[k]);
            let got: Vec<u64> =
                [one.q, one.qd, one.actuator_torque].iter().flatten().map(|v| v.to_bits()).collect();
            let want: Vec<u64> = (0..9).map(|j| reference[WIDTH * j + k]).collect();
            assert_eq!(got, want, "lane {k} differs from the one-lane kernel");
        }
        #[cfg(target_arch = "x86_64")]
        {
            if is_x86_feature_detected!("sse4.1") {
                assert_eq!(bits(&unsafe { sse41(&case) }), reference, "SSE4.1 clone");
                checked += 1;
            }
            if is_x86_feature_detected!("avx2") && is_x86_feature_detected!("fma") {
                assert_eq!(bits(&unsafe { avx2_fma(&case) }), reference, "AVX2 + FMA clone");
                checked += 1;
            }
            if is_x86_feature_detected!("avx512f")
                && is_x86_feature_detected!("avx512vl")
                && is_x86_feature_detected!("avx512dq")
            {
                assert_eq!(bits(&unsafe { avx512(&case) }), reference, "AVX-512 clone");
                checked += 1;
            }
        }
    }
    eprintln!("{checked} instruction-set comparisons");
}

#[test]
fn a_lane_with_zero_substeps_is_left_unchanged() {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let case = random_case(&mut rng);
    let after = baseline(&case);
    for i in 0..3 {
        assert_eq!(after.q[i].0[2].to_bits(), case.0.q[i].0[2].to_bits());
        assert_eq!(after.qd[i].0[2].to_bits(), case.0.qd[i].0[2].to_bits());
        assert_eq!(after.actuator_torque[i].0[2].to_bits(), case.0.actuator_torque[i].0[2].to_bits());
        assert_ne!(after.q[i].0[1].to_bits(), case.0.q[i].0[1].to_bits());
    }
    assert!(BatchLanes::splat(1.0).reduce_max() == 1.0);
}
