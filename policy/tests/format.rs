//! Policy files written by `safetensors.numpy` (tests/fixtures, made by `make_fixtures.py`):
//! the good ones act as an independent float64 NumPy reference does; bad ones, derived from them
//! here, give the documented error naming the key or tensor, never a panic.

use std::collections::HashMap;
use std::path::PathBuf;

use policy::{ActionMode, Kernel, PolicyError, PolicyFile};
use safetensors::tensor::TensorView;
use safetensors::{Dtype, SafeTensors};
use serde_json::{json, Value};

fn fixture(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures").join(name)
}

fn bytes(name: &str) -> Vec<u8> {
    std::fs::read(fixture(&format!("{name}.safetensors"))).unwrap()
}

/// The fixture's tensors (name → dtype, shape, bytes) and metadata.
type Parts = (Vec<(String, Dtype, Vec<usize>, Vec<u8>)>, HashMap<String, String>);

fn parts(name: &str) -> Parts {
    let data = bytes(name);
    let st = SafeTensors::deserialize(&data).unwrap();
    let (_, header) = SafeTensors::read_metadata(&data).unwrap();
    let tensors = st
        .tensors()
        .into_iter()
        .map(|(n, v)| (n, v.dtype(), v.shape().to_vec(), v.data().to_vec()))
        .collect();
    (tensors, header.metadata().clone().unwrap())
}

fn write((tensors, meta): &Parts) -> Vec<u8> {
    let views: Vec<(String, TensorView)> =
        tensors.iter().map(|(n, d, s, b)| (n.clone(), TensorView::new(*d, s.clone(), b).unwrap())).collect();
    safetensors::serialize(views, Some(meta.clone())).unwrap()
}

/// The error of `name` with `edit` applied to its parts.
fn error_of(name: &str, edit: impl FnOnce(&mut Parts)) -> String {
    let mut p = parts(name);
    edit(&mut p);
    let err = PolicyFile::from_bytes(&write(&p)).expect_err("the edited file must be refused");
    err.to_string()
}

fn set(p: &mut Parts, key: &str, value: &str) {
    p.1.insert(key.into(), value.into());
}

#[test]
fn fixtures_act_as_the_numpy_reference() {
    for name in ["ppo_like", "sac_residual_like", "plain_activations"] {
        let policy = PolicyFile::load(fixture(&format!("{name}.safetensors"))).unwrap();
        let doc: Value =
            serde_json::from_str(&std::fs::read_to_string(fixture(&format!("{name}.json"))).unwrap())
                .unwrap();
        let obs: Vec<f32> = doc["obs"]
            .as_array()
            .unwrap()
            .iter()
            .flat_map(|r| r.as_array().unwrap().iter().map(|v| v.as_f64().unwrap() as f32))
            .collect();
        let want: Vec<f64> = doc["actions"]
            .as_array()
            .unwrap()
            .iter()
            .flat_map(|r| r.as_array().unwrap().iter().map(|v| v.as_f64().unwrap()))
            .collect();
        for kernel in [Kernel::Dot, Kernel::Gemm, Kernel::Auto] {
            let mut got = vec![0.0f32; want.len()];
            policy.mlp.act_with(kernel, &obs, &mut got, &mut policy.mlp.scratch(1)).unwrap();
            for (k, (g, w)) in got.iter().zip(&want).enumerate() {
                assert!((f64::from(*g) - w).abs() <= 1e-5, "{name} {kernel:?} [{k}]: {g} vs {w}");
            }
        }
    }
    let ppo = PolicyFile::load(fixture("ppo_like.safetensors")).unwrap();
    assert_eq!(ppo.action_repeat, 10);
    assert_eq!(ppo.env_options.action_mode, ActionMode::Torque);
    assert!(ppo.mlp.normalizer().is_some());
    let sac = PolicyFile::load(fixture("sac_residual_like.safetensors")).unwrap();
    assert_eq!(sac.env_options.action_mode, ActionMode::Residual);
    assert_eq!(sac.env_options.residual_controller, Some(json!("aflsmc")));
    assert_eq!(sac.env_options.residual_scale, 0.2);
    let plain = PolicyFile::load(fixture("plain_activations.safetensors")).unwrap();
    assert!(plain.mlp.normalizer().is_none());
    let scales = plain.env_options.apply_observation_scales(&Default::default());
    assert_eq!(scales.angle_error_rad, 0.05);
}

#[test]
fn a_missing_or_unreadable_file_is_an_error() {
    let err = PolicyFile::load(fixture("nope.safetensors")).unwrap_err();
    assert!(matches!(err, PolicyError::Io { .. }) && err.to_string().contains("nope.safetensors"), "{err}");
    let good = bytes("ppo_like");
    for cut in [0, 4, 8, 20, good.len() / 2, good.len() - 1] {
        let err = PolicyFile::from_bytes(&good[..cut]).unwrap_err();
        assert!(matches!(err, PolicyError::Container(_)), "cut at {cut}: {err}");
    }
    let err = PolicyFile::from_bytes(b"PK\x03\x04 a zip, not a policy").unwrap_err();
    assert!(err.to_string().starts_with("not a valid safetensors file"), "{err}");
}

#[test]
fn missing_unknown_and_bad_metadata_keys_are_named() {
    for key in policy::format::REQUIRED_KEYS {
        let err = error_of("ppo_like", |p| {
            p.1.remove(key);
        });
        assert!(err.starts_with(&format!("metadata key `{key}` is missing")), "{key}: {err}");
    }
    let err = error_of("ppo_like", |p| set(p, "action_repat", "10"));
    assert!(err.contains("unknown metadata key `action_repat`") && err.contains("action_repeat"), "{err}");
    let cases: &[(&str, &str, &str, &str)] = &[
        ("format", "safetensors", "metadata `format`", "spherical-gym/policy"),
        ("format_version", "2", "metadata `format_version`", "export the policy again"),
        ("observation", r#"{"version": 1, "dim": 27}"#, "metadata `observation.dim` = 27", "26"),
        (
            "observation",
            r#"{"version": 0, "dim": 26}"#,
            "metadata `observation.version` = 0",
            "another layout",
        ),
        ("observation", "[1, 26]", "metadata `observation`", "version"),
        ("output", "squash", "metadata `output` = \"squash\"", "clip, rescale or tanh_rescale"),
        ("action_low", "[-1, -1]", "metadata `action_low`", "3 finite numbers"),
        ("action_low", "[-1, -1, \"x\"]", "metadata `action_low[2]`", "finite number"),
        ("action_high", "[1, 1, -2]", "metadata `action_high[2]` = -2", "greater than action_low[2]"),
        ("action_repeat", "0", "metadata `action_repeat` = \"0\"", "[1, 1000]"),
        ("action_repeat", "ten", "metadata `action_repeat`", "[1, 1000]"),
        ("obs_normalization", r#"{"epsilon": 0, "clip_obs": 10}"#, "`obs_normalization.epsilon` = 0", "> 0"),
        ("obs_normalization", r#"{"epsilon": 1e-8}"#, "`obs_normalization.clip_obs` = missing", "> 0"),
        (
            "obs_normalization",
            r#"{"epsilon": 1e-8, "clip_obs": 10, "gamma": 1}"#,
            "`obs_normalization.gamma`",
            "only",
        ),
        ("env_options", r#"{"horizon": 5}"#, "`env_options.horizon`", "the suite defines the environment"),
        (
            "env_options",
            r#"{"action_mode": "voltage"}"#,
            "`env_options.action_mode`",
            "\"torque\" or \"residual\"",
        ),
        (
            "env_options",
            r#"{"residual_controller": "smc"}"#,
            "`env_options.residual_controller`",
            "only used with",
        ),
        (
            "env_options",
            r#"{"action_mode": "residual", "residual_scale": 1.5}"#,
            "`env_options.residual_scale` = 1.5",
            "(0, 1]",
        ),
        (
            "env_options",
            r#"{"observation_scales": {"angle_rad": 0}}"#,
            "`env_options.observation_scales.angle_rad`",
            "",
        ),
        (
            "env_options",
            r#"{"observation_scales": {"speed": 1}}"#,
            "`env_options.observation_scales.speed`",
            "angle_rad",
        ),
        ("env_options", "[]", "metadata `env_options`", "JSON object"),
        ("versions", "\"2.9\"", "metadata `versions`", "JSON object"),
        ("layers", "not json", "metadata `layers`", "invalid JSON"),
        ("layers", "[]", "metadata `layers` = 0 layers", "1 to 64"),
        ("layers", r#"[{"op": "gelu"}]"#, "`layers[0].op` = \"gelu\"", "tanh, relu"),
        ("layers", r#"[{"op": "tanh", "inplace": true}]"#, "`layers[0].inplace`", "no other field"),
        ("layers", r#"[{"op": "tanh"}]"#, "metadata `layers` = no linear layer", "at least one"),
        (
            "layers",
            r#"[{"op": "hardtanh", "min": 1, "max": -1}]"#,
            "`layers[0].max` = -1",
            "greater than min",
        ),
        ("layers", r#"[{"op": "leaky_relu"}]"#, "`layers[0].negative_slope` = missing", "finite number"),
        ("layers", r#"[{"op": "linear", "weight": 3}]"#, "`layers[0].weight` = 3", "tensor name"),
    ];
    for (key, value, head, tail) in cases {
        let err = error_of("ppo_like", |p| set(p, key, value));
        assert!(err.contains(head) && err.contains(tail), "{key} = {value}: {err}");
    }
}

#[test]
fn tensors_are_checked_by_name_shape_and_dtype() {
    // The first layer must take the 26 observations.
    let err = error_of("ppo_like", |p| {
        let layers = r#"[{"op": "linear", "weight": "pi.2.weight", "bias": "pi.2.bias"}]"#;
        set(p, "layers", layers);
    });
    assert!(
        err.contains("tensor `pi.2.weight`: F32 of shape [8, 16]") && err.contains("[n_out, 26]"),
        "{err}"
    );
    // A network whose output is not the 3 actions.
    let err = error_of("ppo_like", |p| {
        set(p, "layers", r#"[{"op": "linear", "weight": "pi.0.weight", "bias": "pi.0.bias"}]"#);
        p.0.retain(|t| t.0.starts_with("pi.0") || t.0.starts_with("obs_norm"));
    });
    assert!(err.contains("a network with 16 outputs") && err.contains("3 outputs"), "{err}");
    // A missing tensor, a bias of the wrong length, float64 weights, a stray tensor.
    let err = error_of("ppo_like", |p| p.0.retain(|t| t.0 != "pi.2.bias"));
    assert!(err.contains("tensor `pi.2.bias` is missing") && err.contains("layers[2].bias"), "{err}");
    let err = error_of("ppo_like", |p| {
        let t = p.0.iter_mut().find(|t| t.0 == "action.bias").unwrap();
        t.2 = vec![2];
        t.3.truncate(8);
    });
    assert!(err.contains("tensor `action.bias`: F32 of shape [2], expected F32 of shape [3]"), "{err}");
    let err = error_of("ppo_like", |p| {
        let t = p.0.iter_mut().find(|t| t.0 == "action.bias").unwrap();
        let v: Vec<u8> =
            t.3.chunks(4)
                .flat_map(|b| f64::from(f32::from_le_bytes(b.try_into().unwrap())).to_le_bytes())
                .collect();
        (t.1, t.3) = (Dtype::F64, v);
    });
    assert!(err.contains("tensor `action.bias`: F64 of shape [3]") && err.contains("float32"), "{err}");
    let err = error_of("ppo_like", |p| p.0.push(("extra".into(), Dtype::F32, vec![1], vec![0; 4])));
    assert!(err.contains("tensor `extra` is not used"), "{err}");
    // Non-finite values and negative variances.
    let err = error_of("ppo_like", |p| {
        let t = p.0.iter_mut().find(|t| t.0 == "pi.0.weight").unwrap();
        t.3[4..8].copy_from_slice(&f32::NAN.to_le_bytes());
    });
    assert!(err.contains("tensor `pi.0.weight`: element 1 = NaN, expected finite values"), "{err}");
    let err = error_of("ppo_like", |p| {
        let t = p.0.iter_mut().find(|t| t.0 == "obs_norm.var").unwrap();
        t.3[..8].copy_from_slice(&(-1.0f64).to_le_bytes());
    });
    assert!(err.contains("tensor `obs_norm.var`: element 0 = -1") && err.contains(">= 0"), "{err}");
    let err = error_of("ppo_like", |p| p.0.retain(|t| t.0 != "obs_norm.mean"));
    assert!(err.contains("tensor `obs_norm.mean` is missing") && err.contains("VecNormalize"), "{err}");
    let err = error_of("ppo_like", |p| {
        let t = p.0.iter_mut().find(|t| t.0 == "obs_norm.mean").unwrap();
        (t.1, t.2) = (Dtype::I64, vec![26]);
    });
    assert!(
        err.contains("tensor `obs_norm.mean`: I64 of shape [26], expected F64 or F32 of shape [26]"),
        "{err}"
    );
    // Without normalization the statistics are stray tensors.
    let err = error_of("ppo_like", |p| set(p, "obs_normalization", "null"));
    assert!(err.contains("tensor `obs_norm.mean` is not used"), "{err}");
}

#[test]
fn a_round_trip_through_the_crate_serializer_loads_identically() {
    let original = PolicyFile::from_bytes(&bytes("sac_residual_like")).unwrap();
    let again = PolicyFile::from_bytes(&write(&parts("sac_residual_like"))).unwrap();
    assert_eq!(original, again);
}
