//! Tests shared by every generator (bounds, derivatives, seeding, serde), and the fixtures the
//! generators' own tests use.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use super::*;

/// Five waypoints over 4.5 s within the default limits.
pub(super) fn waypoint_spec() -> TrajectorySpec {
    TrajectorySpec::Waypoints(WaypointsSpec {
        points_rad: vec![
            [0.0, 0.0, 0.0],
            [0.3, -0.2, 0.5],
            [0.5, 0.4, 1.0],
            [-0.2, 0.1, 1.5],
            [0.0, 0.0, 2.0],
        ],
        times_s: vec![0.0, 1.0, 2.5, 3.0, 4.5],
    })
}

/// A cone with a 1.5 s ramp, random phase, direction and half-angle factor, spinning backwards.
pub(super) fn ramped_cone() -> TrajectorySpec {
    TrajectorySpec::Cone(ConeSpec {
        half_angle_rad: 0.5,
        frequency_hz: 0.8,
        spin_rate_rad_s: -3.0,
        amplitude_scale: [0.5, 1.0],
        phase_rad: 0.3,
        random_phase: true,
        random_direction: true,
        ramp_s: 1.5,
    })
}

/// Every generator with the limits it is designed for.
fn all_specs() -> Vec<(TrajectorySpec, TrajectoryLimits)> {
    let mut v: Vec<_> = PRESET_NAMES
        .iter()
        .map(|n| {
            let limits =
                if *n == "aggressive" { TrajectoryLimits::stress() } else { TrajectoryLimits::default() };
            (TrajectorySpec::preset(n).unwrap(), limits)
        })
        .collect();
    v.push((waypoint_spec(), TrajectoryLimits::default()));
    v.push((ramped_cone(), TrajectoryLimits::default()));
    v.push((
        TrajectorySpec::SmoothSteps(SmoothStepsSpec {
            offset_rad: [0.1, -0.1, 2.0],
            amplitude_rad: [0.4, 0.3, 1.0],
            period_s: 1.0,
            transition_s: 1.0,
            start_at_offset: false,
        }),
        TrajectoryLimits::stress(),
    ));
    v
}

/// Asserts that `spec` fails validation against `limits` with the error naming `field`.
pub(super) fn expect_field(spec: &TrajectorySpec, limits: &TrajectoryLimits, field: &str) {
    match spec.validate(limits) {
        Ok(()) => panic!("{spec:?} accepted, expected an error on {field}"),
        Err(e) => assert_eq!(e.field, field, "{e}"),
    }
}

#[test]
fn presets_and_generators_validate_with_margin() {
    for (spec, limits) in all_specs() {
        spec.validate(&limits).unwrap_or_else(|e| panic!("{}: {e}", spec.name()));
    }
    for name in PRESET_NAMES {
        let spec = TrajectorySpec::preset(name).unwrap();
        let limits =
            if name == "aggressive" { TrajectoryLimits::stress() } else { TrajectoryLimits::default() };
        spec.validate(&limits.scaled(0.9)).unwrap_or_else(|e| panic!("{name} lacks 10% margin: {e}"));
    }
    // The aggressive preset is really aggressive: it does not fit the default limits.
    assert!(TrajectorySpec::preset("aggressive").unwrap().validate(&TrajectoryLimits::default()).is_err());
    assert_eq!(TrajectorySpec::default(), TrajectorySpec::preset("multi_sine").unwrap());
    let err = TrajectorySpec::preset("zigzag").unwrap_err();
    assert_eq!(err.field, "trajectory.preset");
    assert!(err.allowed.contains("aggressive"));
}

#[test]
fn derivatives_match_finite_differences() {
    let h = 1e-5;
    for (spec, limits) in all_specs() {
        for seed in 0..5 {
            let traj = spec.instantiate(&mut ChaCha8Rng::seed_from_u64(seed), &limits);
            for n in 0..400 {
                // Irrational-ish times, avoiding t < h so clamped generators stay smooth.
                let t = 0.0137 + n as f64 * 0.0731 * std::f64::consts::SQRT_2;
                let (rm, r0, rp) =
                    (spec.sample(&traj, t - h), spec.sample(&traj, t), spec.sample(&traj, t + h));
                let qd_fd = (rp.q - rm.q) / (2.0 * h);
                let qdd_fd = (rp.qd - rm.qd) / (2.0 * h);
                for i in 0..3 {
                    assert!(
                        (qd_fd[i] - r0.qd[i]).abs() <= 1e-5 * (1.0 + r0.qd[i].abs()),
                        "{} seed {seed} t {t} axis {i}: qd {} vs fd {}",
                        spec.name(),
                        r0.qd[i],
                        qd_fd[i]
                    );
                    assert!(
                        (qdd_fd[i] - r0.qdd[i]).abs() <= 1e-3 * (1.0 + r0.qdd[i].abs()),
                        "{} seed {seed} t {t} axis {i}: qdd {} vs fd {}",
                        spec.name(),
                        r0.qdd[i],
                        qdd_fd[i]
                    );
                }
            }
        }
    }
}

#[test]
fn bounds_hold_over_long_horizons() {
    for (spec, limits) in all_specs() {
        let tol = 1e-9;
        let mut peak = [0.0_f64; 3];
        for seed in 0..50 {
            let traj = spec.instantiate(&mut ChaCha8Rng::seed_from_u64(seed), &limits);
            for n in 0..=10_000 {
                let r = spec.sample(&traj, n as f64 * 2e-3);
                for i in 0..3 {
                    assert!(r.q[i].is_finite() && r.qd[i].is_finite() && r.qdd[i].is_finite());
                    if i < 2 {
                        peak[0] = peak[0].max(r.q[i].abs());
                    }
                    peak[1] = peak[1].max(r.qd[i].abs());
                    peak[2] = peak[2].max(r.qdd[i].abs());
                }
            }
        }
        let name = spec.name();
        assert!(peak[0] <= limits.angle_rad + tol, "{name}: angle {}", peak[0]);
        assert!(peak[1] <= limits.rate_rad_s + tol, "{name}: rate {}", peak[1]);
        assert!(peak[2] <= limits.accel_rad_s2 + tol, "{name}: accel {}", peak[2]);
    }
}

#[test]
fn seeding_is_reproducible_and_seeds_differ() {
    for (spec, limits) in all_specs() {
        let a = spec.instantiate(&mut ChaCha8Rng::seed_from_u64(7), &limits);
        let b = spec.instantiate(&mut ChaCha8Rng::seed_from_u64(7), &limits);
        let c = spec.instantiate(&mut ChaCha8Rng::seed_from_u64(8), &limits);
        assert_eq!(a, b);
        let mut differs = false;
        for n in 0..500 {
            let t = n as f64 * 0.05;
            assert_eq!(spec.sample(&a, t), spec.sample(&b, t), "{}", spec.name());
            differs |= spec.sample(&a, t) != spec.sample(&c, t);
        }
        let randomized = !matches!(spec, TrajectorySpec::Waypoints(_));
        assert_eq!(differs, randomized, "{}: seeds 7 and 8 differ = {differs}", spec.name());
    }
}

#[test]
fn serde_round_trip() {
    for (spec, _) in all_specs() {
        let json = serde_json::to_string(&spec).unwrap();
        assert!(json.starts_with(&format!("{{\"kind\":\"{}\",", spec.name())), "{json}");
        let back: TrajectorySpec = serde_json::from_str(&json).unwrap();
        assert_eq!(back, spec);
    }
    // Limits: round trip and partial JSON with defaults.
    let limits = TrajectoryLimits::stress();
    let back: TrajectoryLimits = serde_json::from_str(&serde_json::to_string(&limits).unwrap()).unwrap();
    assert_eq!(back, limits);
    let partial: TrajectoryLimits = serde_json::from_str(r#"{"rate_rad_s": 7.0}"#).unwrap();
    assert_eq!(partial, TrajectoryLimits { rate_rad_s: 7.0, ..TrajectoryLimits::default() });
}

/// The JSON of every preset, byte for byte as the struct-variant enum wrote it before the
/// generators got their own spec structs (the documented format must not drift).
#[test]
fn preset_json_is_unchanged() {
    let expected = [
        r#"{"kind":"multi_sine","offset_rad":[0.0,0.0,0.0],"amplitude_rad":[[0.35,0.15],[0.3,0.12],[0.5,0.2]],"frequency_hz":[[0.2,0.5],[0.25,0.6],[0.15,0.4]],"phase_rad":[[],[],[]],"random_phase":true,"amplitude_scale":[0.8,1.2],"spin_rate_rad_s":0.0}"#,
        r#"{"kind":"smooth_steps","offset_rad":[0.0,0.0,0.0],"amplitude_rad":[0.5,0.5,0.6],"period_s":2.0,"transition_s":0.6,"start_at_offset":true}"#,
        r#"{"kind":"cone","half_angle_rad":0.4,"frequency_hz":0.5,"spin_rate_rad_s":2.0,"amplitude_scale":[0.75,1.25],"phase_rad":0.0,"random_phase":true,"random_direction":true,"ramp_s":0.0}"#,
        r#"{"kind":"lissajous","amplitude_rad":[0.5,0.5,0.8],"base_frequency_hz":0.1,"frequency_ratio":[3.0,2.0,1.0],"delta_rad":1.5707963267948966,"random_delta":true}"#,
        r#"{"kind":"multi_sine","offset_rad":[0.0,0.0,0.0],"amplitude_rad":[[0.55,0.22,0.09,0.045],[0.55,0.22,0.09,0.045],[0.8,0.3,0.1,0.04]],"frequency_hz":[[0.5,1.5,3.0,5.0],[0.4,1.3,2.7,4.6],[0.3,1.1,2.5,4.2]],"phase_rad":[[],[],[]],"random_phase":true,"amplitude_scale":[0.85,1.0],"spin_rate_rad_s":0.5}"#,
        r#"{"kind":"constant","q_rad":[0.0,0.0,0.0],"spread_rad":[0.5,0.5,0.5]}"#,
    ];
    for (name, json) in PRESET_NAMES.iter().zip(expected) {
        assert_eq!(serde_json::to_string(&TrajectorySpec::preset(name).unwrap()).unwrap(), json, "{name}");
    }
    let waypoints = TrajectorySpec::Waypoints(WaypointsSpec {
        points_rad: vec![[0.0; 3], [0.1, 0.2, 0.3]],
        times_s: vec![0.0, 1.0],
    });
    assert_eq!(
        serde_json::to_string(&waypoints).unwrap(),
        r#"{"kind":"waypoints","points_rad":[[0.0,0.0,0.0],[0.1,0.2,0.3]],"times_s":[0.0,1.0]}"#
    );
}

/// Each spec struct carries `deny_unknown_fields` (the enum's attribute does not reach inside a
/// newtype variant): an unknown field is rejected for every kind, with a message naming it.
#[test]
fn unknown_fields_and_kinds_are_rejected() {
    for (spec, _) in all_specs() {
        let mut value = serde_json::to_value(&spec).unwrap();
        value.as_object_mut().unwrap().insert("typo_field".into(), 1.into());
        let err = serde_json::from_value::<TrajectorySpec>(value).unwrap_err().to_string();
        assert!(err.starts_with("unknown field `typo_field`, expected"), "{}: {err}", spec.name());
    }
    let err =
        serde_json::from_str::<TrajectorySpec>(r#"{"kind": "constant", "q_rad": [0, 0, 0], "typo": 1}"#)
            .unwrap_err()
            .to_string();
    assert_eq!(err, "unknown field `typo`, expected `q_rad` or `spread_rad`");
    let err = serde_json::from_str::<TrajectorySpec>(r#"{"kind": "spiral"}"#).unwrap_err().to_string();
    assert!(err.starts_with("unknown variant `spiral`, expected one of `multi_sine`"), "{err}");
    let err = serde_json::from_str::<TrajectorySpec>(r#"{"q_rad": [0, 0, 0]}"#).unwrap_err().to_string();
    assert!(err.starts_with("missing field `kind`"), "{err}");
    let err = serde_json::from_str::<TrajectorySpec>(r#"{"kind": "cone", "frequency_hz": 0.5}"#)
        .unwrap_err()
        .to_string();
    assert_eq!(err, "missing field `half_angle_rad`");
}

#[test]
fn limits_are_validated_first() {
    let l = TrajectoryLimits::default();
    let bad = TrajectoryLimits { rate_rad_s: 0.0, ..l };
    expect_field(&TrajectorySpec::default(), &bad, "trajectory_limits.rate_rad_s");
    // Limits are checked before the spec, even when the spec is invalid too.
    let invalid = TrajectorySpec::Constant(ConstantSpec { q_rad: [0.0, 1.2, 0.0], spread_rad: [0.0; 3] });
    expect_field(&invalid, &bad, "trajectory_limits.rate_rad_s");
    assert_eq!(TrajectoryLimits::new(2.0, 5.0, 60.0).unwrap_err().field, "angle_rad");
    assert_eq!(TrajectoryLimits::new(1.0, 5.0, 60.0).unwrap(), l);
}

#[test]
fn names_match() {
    for (spec, limits) in all_specs() {
        let traj = spec.instantiate(&mut ChaCha8Rng::seed_from_u64(0), &limits);
        assert_eq!(traj.name(), spec.name());
    }
}

impl Trajectory {
    /// The reference of a self-contained trajectory (every kind but the multi-sine, whose spec
    /// holds its tables: [`TrajectorySpec::sample`]) at `t_s`, for the generators' own tests.
    pub(crate) fn sample(&self, t_s: f64) -> Reference {
        self.sample_own(t_s).expect("a multi-sine is sampled by its spec")
    }
}
