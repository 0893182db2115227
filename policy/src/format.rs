//! The policy file: a safetensors file whose metadata (string → string) says how to act with its
//! tensors. Written by `spherical-gym export` (the trusted side); read here with every key and
//! tensor validated. The format is documented for submitters in the README ("Submitting a
//! policy") and `docs/evaluation.md`; this is its definition.
//!
//! Metadata (scalars as plain text, structured values as JSON):
//!
//! | key | value |
//! |---|---|
//! | `format` | `spherical-gym/policy` |
//! | `format_version` | `1` |
//! | `observation` | `{"version": OBS_VERSION, "dim": OBS_DIM}` of the environment it was trained on |
//! | `layers` | `[{"op": "linear", "weight": T, "bias": T or null}, {"op": "tanh"}, ...]`; ops `linear`, `tanh`, `relu`, `leaky_relu` (`negative_slope`), `elu` (`alpha`), `hardtanh` (`min`, `max`), `sigmoid` |
//! | `output` | `clip`, `rescale` or `tanh_rescale` ([`OutputMap`]) |
//! | `action_low`, `action_high` | the action bounds, JSON arrays of 3 finite numbers, low < high |
//! | `obs_normalization` | `null`, or `{"epsilon": ε > 0, "clip_obs": c > 0}` with tensors `obs_norm.mean`, `obs_norm.var` |
//! | `action_repeat` | decision hold, control steps per decision, 1 to [`MAX_ACTION_REPEAT`] |
//! | `env_options` | JSON object: `action_mode` (`torque`/`residual`), `residual_controller` (a preset name or a controller description object), `residual_scale` (0, 1], `observation_scales` (partial overrides) |
//! | `algorithm`, `description` | optional, text |
//! | `versions`, `source` | optional, JSON objects (package versions; the exported file and its hashes) |
//!
//! Tensors: the `linear` weights (`F32`, `[n_out, n_in]`, the first n_in = `OBS_DIM`, the last
//! n_out = 3) and biases (`F32`, `[n_out]`), and with normalization `obs_norm.mean` and
//! `obs_norm.var` (`F64` or `F32`, `[OBS_DIM]`, var ≥ 0). Every value finite; no other tensor.

use std::collections::BTreeMap;
use std::path::Path;

use env_core::observation::{ObservationScales, OBS_DIM, OBS_VERSION};
use safetensors::{Dtype, SafeTensors};
use serde_json::{Map, Value};

use crate::error::{short, PolicyError};
use crate::mlp::{Activation, Layer, Linear, Mlp, Normalizer, OutputMap};

/// The value of the `format` key.
pub const FORMAT: &str = "spherical-gym/policy";
/// The format version this crate reads and the exporter writes.
pub const FORMAT_VERSION: u32 = 1;
/// Largest decision hold: 1 s at 1 kHz (the evaluation's limit for sidecars too).
pub const MAX_ACTION_REPEAT: u32 = 1000;
/// Action width of the environment.
pub const ACTION_DIM: usize = 3;
/// Most layers (dense and activation) a file may list.
pub const MAX_LAYERS: usize = 64;
/// Widest dense layer accepted.
pub const MAX_WIDTH: usize = 4096;

/// Metadata keys every file has.
pub const REQUIRED_KEYS: [&str; 10] = [
    "format",
    "format_version",
    "observation",
    "layers",
    "output",
    "action_low",
    "action_high",
    "obs_normalization",
    "action_repeat",
    "env_options",
];
/// Informational keys a file may have.
pub const OPTIONAL_KEYS: [&str; 4] = ["algorithm", "description", "versions", "source"];

/// Environment options a policy brings (the same set, and rules, as the Python evaluation's
/// `POLICY_ENV_OPTIONS`).
pub const ENV_OPTION_KEYS: [&str; 4] =
    ["action_mode", "residual_controller", "residual_scale", "observation_scales"];

/// How the action becomes torque.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ActionMode {
    /// τ = a·τ_max.
    Torque,
    /// τ = τ_ctrl + s·a·τ_max on top of a reference controller.
    Residual,
}

/// The validated `env_options`.
#[derive(Clone, Debug, PartialEq)]
pub struct EnvOptions {
    /// The action mode.
    pub action_mode: ActionMode,
    /// Residual mode: the controller, as a preset name (JSON string) or a controller description
    /// (JSON object); resolved by `baselines` (it knows the controllers). `None` in torque mode.
    pub residual_controller: Option<Value>,
    /// s ∈ (0, 1] (1 in torque mode).
    pub residual_scale: f64,
    /// Observation scale overrides (field, value), applied over the suite's scales.
    pub observation_scales: Vec<(String, f64)>,
    /// The options as written (for descriptions).
    pub raw: Map<String, Value>,
}

impl EnvOptions {
    /// `scales` with this policy's overrides applied.
    pub fn apply_observation_scales(&self, scales: &ObservationScales) -> ObservationScales {
        let mut out = *scales;
        for (field, value) in &self.observation_scales {
            match field.as_str() {
                "angle_error_rad" => out.angle_error_rad = *value,
                "rate_error_rad_s" => out.rate_error_rad_s = *value,
                "angle_rad" => out.angle_rad = *value,
                "rate_rad_s" => out.rate_rad_s = *value,
                "accel_rad_s2" => out.accel_rad_s2 = *value,
                _ => unreachable!("checked when parsed"),
            }
        }
        out
    }
}

/// A validated policy file.
#[derive(Clone, Debug, PartialEq)]
pub struct PolicyFile {
    /// The network.
    pub mlp: Mlp,
    /// Control steps per decision.
    pub action_repeat: u32,
    /// How actions become torque and how observations are scaled.
    pub env_options: EnvOptions,
    /// The whole metadata, as stored.
    pub metadata: BTreeMap<String, String>,
}

impl PolicyFile {
    /// Reads and validates the file at `path`.
    pub fn load(path: impl AsRef<Path>) -> Result<Self, PolicyError> {
        let path = path.as_ref();
        let bytes = std::fs::read(path)
            .map_err(|source| PolicyError::Io { path: path.display().to_string(), source })?;
        Self::from_bytes(&bytes)
    }

    /// Validates the bytes of a policy file.
    pub fn from_bytes(bytes: &[u8]) -> Result<Self, PolicyError> {
        let st = SafeTensors::deserialize(bytes).map_err(|e| PolicyError::Container(e.to_string()))?;
        let (_, header) =
            SafeTensors::read_metadata(bytes).map_err(|e| PolicyError::Container(e.to_string()))?;
        let metadata: BTreeMap<String, String> =
            header.metadata().clone().unwrap_or_default().into_iter().collect();
        let meta = Meta(&metadata);
        let allowed = || REQUIRED_KEYS.iter().chain(&OPTIONAL_KEYS).copied().collect::<Vec<_>>().join(", ");
        if let Some(key) = metadata
            .keys()
            .find(|k| !REQUIRED_KEYS.contains(&k.as_str()) && !OPTIONAL_KEYS.contains(&k.as_str()))
        {
            return Err(PolicyError::UnknownKey { key: key.clone(), allowed: allowed() });
        }
        let format = meta.text("format", "\"spherical-gym/policy\" (a spherical-gym policy file)")?;
        if format != FORMAT {
            return Err(PolicyError::bad("format", format!("{format:?}"), format!("{FORMAT:?}")));
        }
        let version = meta.text("format_version", "1")?;
        if version.parse::<u32>() != Ok(FORMAT_VERSION) {
            return Err(PolicyError::bad(
                "format_version",
                format!("{version:?}"),
                format!("{FORMAT_VERSION} (the version this build reads; export the policy again)"),
            ));
        }
        check_observation(&meta)?;
        let mut used = Vec::new();
        let layers = parse_layers(&meta, &st, &mut used)?;
        let output = match meta.text("output", "clip, rescale or tanh_rescale")? {
            "clip" => OutputMap::Clip,
            "rescale" => OutputMap::Rescale,
            "tanh_rescale" => OutputMap::TanhRescale,
            other => {
                return Err(PolicyError::bad("output", format!("{other:?}"), "clip, rescale or tanh_rescale"))
            }
        };
        let low = bounds(&meta, "action_low")?;
        let high = bounds(&meta, "action_high")?;
        if let Some(i) = (0..ACTION_DIM).find(|&i| low[i] >= high[i]) {
            return Err(PolicyError::bad(
                format!("action_high[{i}]"),
                high[i],
                format!("greater than action_low[{i}] = {}", low[i]),
            ));
        }
        let normalizer = parse_normalization(&meta, &st, &mut used)?;
        let mut names = st.names();
        names.sort_unstable(); // the first stray tensor in name order, whatever the header's order
        for name in names {
            if !used.iter().any(|u| u == name) {
                return Err(PolicyError::UnusedTensor { name: name.to_string() });
            }
        }
        let repeat_text = meta.text("action_repeat", format!("an integer in [1, {MAX_ACTION_REPEAT}]"))?;
        let action_repeat = match repeat_text.parse::<u32>() {
            Ok(k) if (1..=MAX_ACTION_REPEAT).contains(&k) => k,
            _ => {
                return Err(PolicyError::bad(
                    "action_repeat",
                    format!("{repeat_text:?}"),
                    format!("an integer in [1, {MAX_ACTION_REPEAT}]"),
                ))
            }
        };
        let env_options = parse_env_options(&meta)?;
        for key in ["versions", "source"] {
            if metadata.contains_key(key) && !matches!(meta.json(key, "a JSON object")?, Value::Object(_)) {
                return Err(PolicyError::bad(key, &metadata[key], "a JSON object"));
            }
        }
        let mlp = Mlp::new(OBS_DIM, normalizer, layers, output, low.to_vec(), high.to_vec());
        Ok(Self { mlp, action_repeat, env_options, metadata })
    }
}

/// The metadata with typed getters whose errors name the key.
struct Meta<'a>(&'a BTreeMap<String, String>);

impl Meta<'_> {
    fn text(&self, key: &str, expected: impl Into<String>) -> Result<&str, PolicyError> {
        self.0
            .get(key)
            .map(String::as_str)
            .ok_or_else(|| PolicyError::MissingKey { key: key.to_string(), expected: expected.into() })
    }

    fn json(&self, key: &str, expected: &str) -> Result<Value, PolicyError> {
        let text = self.text(key, expected)?;
        serde_json::from_str(text)
            .map_err(|e| PolicyError::bad(key, text, format!("{expected} (invalid JSON: {e})")))
    }
}

fn check_observation(meta: &Meta) -> Result<(), PolicyError> {
    let expected =
        format!("{{\"version\": {OBS_VERSION}, \"dim\": {OBS_DIM}}} (this environment's observation)");
    let value = meta.json("observation", &expected)?;
    let Value::Object(obj) = &value else { return Err(PolicyError::bad("observation", &value, expected)) };
    if let Some(key) = obj.keys().find(|k| *k != "version" && *k != "dim") {
        return Err(PolicyError::bad(
            format!("observation.{key}"),
            "an unknown field",
            "only version and dim",
        ));
    }
    for (field, want) in [("version", OBS_VERSION as u64), ("dim", OBS_DIM as u64)] {
        let got = obj.get(field).and_then(Value::as_u64);
        if got != Some(want) {
            let shown = obj.get(field).map_or("missing".to_string(), Value::to_string);
            return Err(PolicyError::bad(
                format!("observation.{field}"),
                shown,
                format!("{want} (this environment's observation {field}; the policy was trained on another layout)"),
            ));
        }
    }
    Ok(())
}

fn number(v: Option<&Value>, key: &str, expected: &str) -> Result<f64, PolicyError> {
    match v.and_then(Value::as_f64) {
        Some(x) if x.is_finite() => Ok(x),
        _ => Err(PolicyError::bad(key, v.map_or("missing".to_string(), Value::to_string), expected)),
    }
}

fn bounds(meta: &Meta, key: &str) -> Result<[f32; ACTION_DIM], PolicyError> {
    let expected = format!("a JSON array of {ACTION_DIM} finite numbers");
    let value = meta.json(key, &expected)?;
    match &value {
        Value::Array(items) if items.len() == ACTION_DIM => {
            let mut out = [0.0f32; ACTION_DIM];
            for (i, item) in items.iter().enumerate() {
                let x = number(Some(item), &format!("{key}[{i}]"), "a finite number")?;
                out[i] = x as f32;
                if !out[i].is_finite() {
                    return Err(PolicyError::bad(format!("{key}[{i}]"), x, "a number within float32 range"));
                }
            }
            Ok(out)
        }
        _ => Err(PolicyError::bad(key, &value, expected)),
    }
}

fn dtype_name(d: Dtype) -> String {
    format!("{d:?}")
}

/// The f32 values of tensor `name`, checked to be `F32` of `shape` and finite.
fn f32_tensor(st: &SafeTensors, name: &str, shape: &[usize], who: &str) -> Result<Vec<f32>, PolicyError> {
    let expected = format!("F32 of shape {shape:?}");
    let view = st.tensor(name).map_err(|_| PolicyError::MissingTensor {
        name: name.to_string(),
        expected: format!("{expected} (named by {who})"),
    })?;
    if view.dtype() != Dtype::F32 || view.shape() != shape {
        let why = if view.dtype() == Dtype::F32 {
            ""
        } else {
            "; the MLP computes in float32, as SB3's policies do"
        };
        return Err(PolicyError::BadTensor {
            name: name.to_string(),
            got: format!("{} of shape {:?}", dtype_name(view.dtype()), view.shape()),
            expected: format!("{expected} (named by {who}{why})"),
        });
    }
    let values: Vec<f32> =
        view.data().chunks_exact(4).map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]])).collect();
    if let Some(k) = values.iter().position(|v| !v.is_finite()) {
        return Err(PolicyError::BadTensor {
            name: name.to_string(),
            got: format!("element {k} = {}", values[k]),
            expected: "finite values".into(),
        });
    }
    Ok(values)
}

/// The values of tensor `name` as f64, checked to be `F64` or `F32` of shape `[n]` and finite.
fn f64_vector(st: &SafeTensors, name: &str, n: usize) -> Result<Vec<f64>, PolicyError> {
    let expected = format!("F64 or F32 of shape [{n}]");
    let view = st.tensor(name).map_err(|_| PolicyError::MissingTensor {
        name: name.to_string(),
        expected: format!("{expected} (the VecNormalize statistics `obs_normalization` asks for)"),
    })?;
    let values: Vec<f64> = match view.dtype() {
        Dtype::F64 if view.shape() == [n] => {
            view.data().chunks_exact(8).map(|b| f64::from_le_bytes(b.try_into().expect("8 bytes"))).collect()
        }
        Dtype::F32 if view.shape() == [n] => view
            .data()
            .chunks_exact(4)
            .map(|b| f64::from(f32::from_le_bytes(b.try_into().expect("4 bytes"))))
            .collect(),
        d => {
            return Err(PolicyError::BadTensor {
                name: name.to_string(),
                got: format!("{} of shape {:?}", dtype_name(d), view.shape()),
                expected,
            })
        }
    };
    if let Some(k) = values.iter().position(|v| !v.is_finite()) {
        return Err(PolicyError::BadTensor {
            name: name.to_string(),
            got: format!("element {k} = {}", values[k]),
            expected: "finite values".into(),
        });
    }
    Ok(values)
}

fn parse_layers(meta: &Meta, st: &SafeTensors, used: &mut Vec<String>) -> Result<Vec<Layer>, PolicyError> {
    let expected = "a JSON array of layer objects ({\"op\": \"linear\", \"weight\": ..., \"bias\": ...}, {\"op\": \"tanh\"}, ...)";
    let value = meta.json("layers", expected)?;
    let Value::Array(items) = &value else { return Err(PolicyError::bad("layers", &value, expected)) };
    if items.is_empty() || items.len() > MAX_LAYERS {
        return Err(PolicyError::bad(
            "layers",
            format!("{} layers", items.len()),
            format!("1 to {MAX_LAYERS} layers"),
        ));
    }
    let ops = "linear, tanh, relu, leaky_relu, elu, hardtanh, sigmoid";
    let mut width = OBS_DIM;
    let mut layers = Vec::with_capacity(items.len());
    for (k, item) in items.iter().enumerate() {
        let at = |field: &str| format!("layers[{k}].{field}");
        let Value::Object(obj) = item else {
            return Err(PolicyError::bad(format!("layers[{k}]"), item, "a layer object with an \"op\""));
        };
        let op = obj.get("op").and_then(Value::as_str).ok_or_else(|| {
            PolicyError::bad(
                at("op"),
                obj.get("op").map_or("missing".into(), Value::to_string),
                format!("one of {ops}"),
            )
        })?;
        let fields: &[&str] = match op {
            "linear" => &["weight", "bias"],
            "leaky_relu" => &["negative_slope"],
            "elu" => &["alpha"],
            "hardtanh" => &["min", "max"],
            "tanh" | "relu" | "sigmoid" => &[],
            other => return Err(PolicyError::bad(at("op"), format!("{other:?}"), format!("one of {ops}"))),
        };
        if let Some(extra) = obj.keys().find(|f| *f != "op" && !fields.contains(&f.as_str())) {
            let allowed = if fields.is_empty() {
                "no other field".to_string()
            } else {
                format!("only {}", fields.join(", "))
            };
            return Err(PolicyError::bad(at(extra), "an unknown field", format!("`{op}` takes {allowed}")));
        }
        let param = |f: &str| number(obj.get(f), &at(f), "a finite number").map(|x| x as f32);
        let layer = match op {
            "linear" => {
                let name = match obj.get("weight") {
                    Some(Value::String(s)) => s.clone(),
                    other => {
                        return Err(PolicyError::bad(
                            at("weight"),
                            other.map_or("missing".into(), Value::to_string),
                            "a tensor name",
                        ))
                    }
                };
                let who = format!("layers[{k}].weight");
                let view = st.tensor(&name).map_err(|_| PolicyError::MissingTensor {
                    name: name.clone(),
                    expected: format!("F32 of shape [n_out, {width}] (named by {who})"),
                })?;
                let n_out = match view.shape() {
                    [n_out, n_in] if *n_in == width && (1..=MAX_WIDTH).contains(n_out) => *n_out,
                    shape => {
                        return Err(PolicyError::BadTensor {
                            name,
                            got: format!("{} of shape {shape:?}", dtype_name(view.dtype())),
                            expected: format!(
                            "F32 of shape [n_out, {width}] with n_out in [1, {MAX_WIDTH}] (named by {who}: \
                                 its input is the {width} outputs before it)"
                        ),
                        })
                    }
                };
                let weight = f32_tensor(st, &name, &[n_out, width], &who)?;
                used.push(name);
                let bias = match obj.get("bias") {
                    None | Some(Value::Null) => Vec::new(),
                    Some(Value::String(b)) => {
                        let values = f32_tensor(st, b, &[n_out], &format!("layers[{k}].bias"))?;
                        used.push(b.clone());
                        values
                    }
                    Some(other) => return Err(PolicyError::bad(at("bias"), other, "a tensor name or null")),
                };
                let layer = Linear { n_in: width, n_out, weight, bias };
                width = n_out;
                Layer::Linear(layer)
            }
            "tanh" => Layer::Activation(Activation::Tanh),
            "relu" => Layer::Activation(Activation::Relu),
            "sigmoid" => Layer::Activation(Activation::Sigmoid),
            "leaky_relu" => {
                Layer::Activation(Activation::LeakyRelu { negative_slope: param("negative_slope")? })
            }
            "elu" => Layer::Activation(Activation::Elu { alpha: param("alpha")? }),
            "hardtanh" => {
                let (min, max) = (param("min")?, param("max")?);
                if min >= max {
                    return Err(PolicyError::bad(at("max"), max, format!("greater than min = {min}")));
                }
                Layer::Activation(Activation::Hardtanh { min, max })
            }
            _ => unreachable!("ops matched above"),
        };
        layers.push(layer);
    }
    if !layers.iter().any(|l| matches!(l, Layer::Linear(_))) {
        return Err(PolicyError::bad("layers", "no linear layer", "at least one linear layer"));
    }
    if width != ACTION_DIM {
        return Err(PolicyError::bad(
            "layers",
            format!("a network with {width} outputs"),
            format!("{ACTION_DIM} outputs (the action)"),
        ));
    }
    Ok(layers)
}

fn parse_normalization(
    meta: &Meta,
    st: &SafeTensors,
    used: &mut Vec<String>,
) -> Result<Option<Normalizer>, PolicyError> {
    let expected = "null or {\"epsilon\": e > 0, \"clip_obs\": c > 0}";
    let value = meta.json("obs_normalization", expected)?;
    let obj = match &value {
        Value::Null => return Ok(None),
        Value::Object(obj) => obj,
        _ => return Err(PolicyError::bad("obs_normalization", &value, expected)),
    };
    if let Some(key) = obj.keys().find(|k| *k != "epsilon" && *k != "clip_obs") {
        return Err(PolicyError::bad(
            format!("obs_normalization.{key}"),
            "an unknown field",
            "only epsilon and clip_obs",
        ));
    }
    let positive = |f: &str| {
        let key = format!("obs_normalization.{f}");
        let x = number(obj.get(f), &key, "a finite number > 0")?;
        if x > 0.0 {
            Ok(x)
        } else {
            Err(PolicyError::bad(key, x, "a finite number > 0"))
        }
    };
    let (epsilon, clip) = (positive("epsilon")?, positive("clip_obs")?);
    let mean = f64_vector(st, "obs_norm.mean", OBS_DIM)?;
    let var = f64_vector(st, "obs_norm.var", OBS_DIM)?;
    if let Some(k) = var.iter().position(|v| *v < 0.0) {
        return Err(PolicyError::BadTensor {
            name: "obs_norm.var".into(),
            got: format!("element {k} = {}", var[k]),
            expected: "variances >= 0".into(),
        });
    }
    used.push("obs_norm.mean".into());
    used.push("obs_norm.var".into());
    Ok(Some(Normalizer::new(mean, &var, epsilon, clip)))
}

fn parse_env_options(meta: &Meta) -> Result<EnvOptions, PolicyError> {
    let expected = format!("a JSON object with keys among {}", ENV_OPTION_KEYS.join(", "));
    let value = meta.json("env_options", &expected)?;
    let Value::Object(raw) = value else { return Err(PolicyError::bad("env_options", value, expected)) };
    if let Some(key) = raw.keys().find(|k| !ENV_OPTION_KEYS.contains(&k.as_str())) {
        return Err(PolicyError::bad(
            format!("env_options.{key}"),
            "an unknown option",
            format!(
                "one of {} (the suite defines the environment; a policy brings only how its actions become \
                 torque and how its observations are scaled)",
                ENV_OPTION_KEYS.join(", ")
            ),
        ));
    }
    let action_mode = match raw.get("action_mode") {
        None => ActionMode::Torque,
        Some(Value::String(s)) if s == "torque" => ActionMode::Torque,
        Some(Value::String(s)) if s == "residual" => ActionMode::Residual,
        Some(other) => {
            return Err(PolicyError::bad("env_options.action_mode", other, "\"torque\" or \"residual\""))
        }
    };
    let residual_scale = match raw.get("residual_scale") {
        None | Some(Value::Null) => 1.0,
        Some(v) => {
            let s = number(Some(v), "env_options.residual_scale", "a number in (0, 1]")?;
            if !(s > 0.0 && s <= 1.0) || v.is_boolean() {
                return Err(PolicyError::bad("env_options.residual_scale", v, "a number in (0, 1]"));
            }
            s
        }
    };
    let residual_controller = match (action_mode, raw.get("residual_controller")) {
        (ActionMode::Torque, None | Some(Value::Null)) => None,
        (ActionMode::Torque, Some(v)) => {
            return Err(PolicyError::bad(
                "env_options.residual_controller",
                v,
                "absent: it is only used with action_mode \"residual\"",
            ))
        }
        (ActionMode::Residual, None | Some(Value::Null)) => Some(Value::String("aflsmc".into())),
        (ActionMode::Residual, Some(v @ (Value::String(_) | Value::Object(_)))) => Some(v.clone()),
        (ActionMode::Residual, Some(v)) => {
            return Err(PolicyError::bad(
                "env_options.residual_controller",
                v,
                "a controller preset name or a controller description object",
            ))
        }
    };
    if action_mode == ActionMode::Torque && residual_scale != 1.0 {
        return Err(PolicyError::bad(
            "env_options.residual_scale",
            residual_scale,
            "absent or 1: it is only used with action_mode \"residual\"",
        ));
    }
    let mut observation_scales = Vec::new();
    match raw.get("observation_scales") {
        None | Some(Value::Null) => {}
        Some(Value::Object(map)) => {
            let fields = ["angle_error_rad", "rate_error_rad_s", "angle_rad", "rate_rad_s", "accel_rad_s2"];
            for (field, v) in map {
                let key = format!("env_options.observation_scales.{field}");
                if !fields.contains(&field.as_str()) {
                    return Err(PolicyError::bad(
                        key,
                        "an unknown scale",
                        format!("one of {}", fields.join(", ")),
                    ));
                }
                observation_scales.push((field.clone(), number(Some(v), &key, "a finite number")?));
            }
            let options = EnvOptions {
                action_mode,
                residual_controller: None,
                residual_scale,
                observation_scales: observation_scales.clone(),
                raw: Map::new(),
            };
            options.apply_observation_scales(&ObservationScales::default()).validate().map_err(|e| {
                PolicyError::bad(
                    format!("env_options.observation_scales.{}", e.field),
                    short(&e.value),
                    e.allowed,
                )
            })?;
        }
        Some(other) => {
            return Err(PolicyError::bad("env_options.observation_scales", other, "a JSON object of scales"))
        }
    }
    Ok(EnvOptions { action_mode, residual_controller, residual_scale, observation_scales, raw })
}
