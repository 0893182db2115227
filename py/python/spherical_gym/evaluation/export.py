"""``spherical-gym export``: a stable-baselines3 model as a safetensors policy file.

Run on the trusted side: it loads the ``.zip`` (and its ``*_vecnormalize.pkl``) with
stable-baselines3, which unpickles them. The file it writes holds the deterministic actor's
weights, the VecNormalize observation statistics, and metadata saying how to act exactly as
``model.predict(VecNormalize.normalize_obs(obs), deterministic=True)`` does; the format is defined
in ``policy/src/format.rs`` and summarized in the README ("Submitting a policy"). Evaluating the
file (``spherical_gym.evaluation.policies.SafetensorsPolicy``) runs no code from it.

Which network is the actor:

- PPO, A2C: ``mlp_extractor.policy_net`` then ``action_net``; the Gaussian's mode is the mean, which
  ``predict`` clips to the action bounds (``output = "clip"``; with gSDE and ``squash_output`` the
  mode is squashed: ``tanh_rescale``);
- SAC: ``actor.latent_pi`` then ``actor.mu`` (with gSDE, ``mu`` ends in a Hardtanh); the squashed
  Gaussian's mode is tanh(mean), rescaled to the bounds (``tanh_rescale``);
- TD3, DDPG: ``actor.mu``, which ends in Tanh; rescaled to the bounds (``rescale``).

Before the file is written its actions are checked against ``predict`` on 256 observations drawn
around the VecNormalize statistics: an export that would not act as the model does is an error.
"""

from __future__ import annotations

import json
import zipfile
from pathlib import Path
from typing import Any

import numpy as np

from .io import atomic_write
from .policies import SB3Policy

__all__ = ["EXPORT_TOLERANCE", "SUPPORTED_ALGORITHMS", "export_policy", "policy_bytes"]

#: Algorithms whose deterministic actor the exporter knows.
SUPPORTED_ALGORITHMS = ("ppo", "a2c", "sac", "td3", "ddpg")
#: Largest |action difference| between the exported file and ``predict`` accepted at export.
EXPORT_TOLERANCE = 1e-5


def _modules(module: Any) -> list[tuple[str, Any]]:
    """The leaf modules of a (possibly nested) ``nn.Sequential``, or the module itself, with names."""
    from torch import nn

    if isinstance(module, nn.Sequential):
        out: list[tuple[str, Any]] = []
        for name, child in module.named_children():
            out += [(f"{name}.{sub}" if sub else name, leaf) for sub, leaf in _modules(child)]
        return out
    return [("", module)]


def torch_layers(prefix: str, module: Any, tensors: dict[str, np.ndarray]) -> list[dict[str, Any]]:
    """The layers of a torch module as format entries, adding the weights to ``tensors``.

    Raises:
        ValueError: a module the format has no op for (the message names it and lists the ops).
    """
    from torch import nn

    layers: list[dict[str, Any]] = []
    for sub, m in _modules(module):
        name = f"{prefix}.{sub}" if sub else prefix
        if isinstance(m, nn.Linear):
            weight = m.weight.detach().cpu().numpy()
            if weight.dtype != np.float32:
                raise ValueError(f"layer {name}: weights of dtype {weight.dtype}, the format takes float32")
            tensors[f"{name}.weight"] = np.ascontiguousarray(weight)
            entry: dict[str, Any] = {"op": "linear", "weight": f"{name}.weight", "bias": None}
            if m.bias is not None:
                tensors[f"{name}.bias"] = np.ascontiguousarray(m.bias.detach().cpu().numpy())
                entry["bias"] = f"{name}.bias"
            layers.append(entry)
        elif isinstance(m, nn.Tanh):
            layers.append({"op": "tanh"})
        elif isinstance(m, nn.ReLU):
            layers.append({"op": "relu"})
        elif isinstance(m, nn.LeakyReLU):
            layers.append({"op": "leaky_relu", "negative_slope": float(m.negative_slope)})
        elif isinstance(m, nn.ELU):
            layers.append({"op": "elu", "alpha": float(m.alpha)})
        elif isinstance(m, nn.Hardtanh):  # ReLU6 is a Hardtanh(0, 6) and exports as one
            layers.append({"op": "hardtanh", "min": float(m.min_val), "max": float(m.max_val)})
        elif isinstance(m, nn.Sigmoid):
            layers.append({"op": "sigmoid"})
        elif isinstance(m, nn.Identity | nn.Flatten):
            continue
        else:
            raise ValueError(
                f"cannot export layer {name} ({type(m).__name__}): the policy format has Linear, Tanh, ReLU, "
                "LeakyReLU, ELU, Hardtanh and Sigmoid"
            )
    return layers


def _actor(model: Any, algo: str) -> tuple[list[dict[str, Any]], dict[str, np.ndarray], str]:
    """(layers, tensors, output map) of the deterministic actor of ``model``."""
    from stable_baselines3.common.distributions import (
        DiagGaussianDistribution,
        SquashedDiagGaussianDistribution,
        StateDependentNoiseDistribution,
    )
    from stable_baselines3.common.torch_layers import FlattenExtractor

    policy = model.policy
    tensors: dict[str, np.ndarray] = {}
    if algo in ("ppo", "a2c"):
        extractor = getattr(policy, "pi_features_extractor", policy.features_extractor)
        if not isinstance(extractor, FlattenExtractor):
            raise ValueError(f"cannot export a {type(extractor).__name__} features extractor (only Flatten)")
        layers = torch_layers("mlp_extractor.policy_net", policy.mlp_extractor.policy_net, tensors)
        layers += torch_layers("action_net", policy.action_net, tensors)
        dist = policy.action_dist
        if isinstance(dist, StateDependentNoiseDistribution):
            output = "tanh_rescale" if dist.bijector is not None else "clip"
        elif isinstance(dist, DiagGaussianDistribution):
            output = "clip"
        else:
            raise ValueError(f"cannot export a {type(dist).__name__} action distribution (only Gaussian)")
        if policy.squash_output != (output == "tanh_rescale"):
            raise ValueError("squash_output and the action distribution disagree: cannot export")
    elif algo == "sac":
        actor = policy.actor
        if not isinstance(actor.features_extractor, FlattenExtractor):
            raise ValueError(f"cannot export a {type(actor.features_extractor).__name__} features extractor")
        layers = torch_layers("actor.latent_pi", actor.latent_pi, tensors)
        layers += torch_layers("actor.mu", actor.mu, tensors)
        if not isinstance(
            actor.action_dist, SquashedDiagGaussianDistribution | StateDependentNoiseDistribution
        ):
            raise ValueError(f"cannot export a {type(actor.action_dist).__name__} action distribution")
        output = "tanh_rescale"
    elif algo in ("td3", "ddpg"):
        actor = policy.actor
        if not isinstance(actor.features_extractor, FlattenExtractor):
            raise ValueError(f"cannot export a {type(actor.features_extractor).__name__} features extractor")
        layers = torch_layers("actor.mu", actor.mu, tensors)
        output = "rescale"
    else:
        raise ValueError(
            f"cannot export a {algo.upper()} model: the exporter knows the actors of "
            f"{', '.join(a.upper() for a in SUPPORTED_ALGORITHMS)}"
        )
    return layers, tensors, output


def _versions(path: Path) -> dict[str, str]:
    import safetensors
    import stable_baselines3
    import torch

    from .leaderboard import _package_version

    versions = {
        "spherical_gym": _package_version(),
        "stable_baselines3": stable_baselines3.__version__,
        "torch": torch.__version__,
        "numpy": np.__version__,
        "safetensors": safetensors.__version__,
    }
    try:
        with zipfile.ZipFile(path) as zf:
            versions["saved_with_stable_baselines3"] = zf.read("_stable_baselines3_version").decode().strip()
    except (KeyError, zipfile.BadZipFile, UnicodeDecodeError):
        pass
    return versions


def policy_bytes(sb3: SB3Policy) -> bytes:
    """The policy file of a loaded :class:`SB3Policy` (its model, statistics and sidecar)."""
    from safetensors.numpy import save

    from spherical_gym._native import OBS_DIM, OBS_VERSION, POLICY_FORMAT, POLICY_FORMAT_VERSION

    model = sb3.model
    obs_shape, act_space = model.observation_space.shape, model.action_space
    if obs_shape != (OBS_DIM,) or getattr(act_space, "shape", None) != (3,):
        raise ValueError(
            f"{str(sb3.path)!r}: a model for observations {obs_shape} and actions "
            f"{getattr(act_space, 'shape', act_space)}, this environment's are ({OBS_DIM},) and (3,)"
        )
    layers, tensors, output = _actor(model, sb3.algo)
    normalization = None
    vn = sb3.vecnormalize
    if vn is not None and vn.norm_obs:
        normalization = {"epsilon": float(vn.epsilon), "clip_obs": float(vn.clip_obs)}
        tensors["obs_norm.mean"] = np.ascontiguousarray(vn.obs_rms.mean)
        tensors["obs_norm.var"] = np.ascontiguousarray(vn.obs_rms.var)
    # The hashes of the bytes SB3Policy loaded (not of the files read again: they may have changed).
    source: dict[str, str] = {"model": sb3.path.name, "model_sha256": sb3.sha256["model"]}
    for kind, path in (("vecnormalize", sb3.stats_path), ("sidecar", sb3.sidecar_path)):
        if path is not None and kind in sb3.sha256:
            source[kind], source[f"{kind}_sha256"] = path.name, sb3.sha256[kind]
    metadata = {
        "format": POLICY_FORMAT,
        "format_version": str(POLICY_FORMAT_VERSION),
        "observation": json.dumps({"version": OBS_VERSION, "dim": OBS_DIM}),
        "layers": json.dumps(layers),
        "output": output,
        "action_low": json.dumps([float(v) for v in act_space.low]),
        "action_high": json.dumps([float(v) for v in act_space.high]),
        "obs_normalization": json.dumps(normalization),
        "action_repeat": str(sb3.action_repeat),
        "env_options": json.dumps(sb3.env_options, sort_keys=True),
        "algorithm": sb3.algo,
        "versions": json.dumps(_versions(sb3.path), sort_keys=True),
        "source": json.dumps(source, sort_keys=True),
    }
    return save(tensors, metadata=metadata)


def check_export(sb3: SB3Policy, data: bytes, n: int = 256, seed: int = 0) -> float:
    """Largest |action difference| between the policy file ``data`` and the model's ``predict``
    (with its VecNormalize statistics) on ``n`` observations around the statistics."""
    from spherical_gym._native import OBS_DIM, PolicyFile

    rng = np.random.default_rng(seed)
    vn = sb3.vecnormalize
    if vn is not None and vn.norm_obs:
        obs = vn.obs_rms.mean + rng.normal(size=(n, OBS_DIM)) * np.sqrt(vn.obs_rms.var) * 1.5
    else:
        obs = rng.normal(size=(n, OBS_DIM))
    obs = obs.astype(np.float32)
    normalized = vn.normalize_obs(obs) if vn is not None else obs
    want, _ = sb3.model.predict(normalized, deterministic=True)
    got = PolicyFile.from_bytes(data).predict(obs)
    return float(np.max(np.abs(np.asarray(want, dtype=np.float64) - got)))


def export_policy(model: str | Path, out: str | Path | None = None, normalization: bool = True) -> Path:
    """Writes the safetensors policy file of the stable-baselines3 model ``model`` (``ALGO:PATH``
    accepted) to ``out`` (default: beside it, ``.safetensors``); returns the path written.

    Unpickles the model and its statistics: run it only on files you trust.

    Raises:
        ValueError: the model, its statistics or sidecar is missing or invalid, its algorithm or a
            layer cannot be exported, or the written file would not act as ``predict`` does.
    """
    from .policies import SB3_ALGORITHMS

    text = str(model)
    head, sep, tail = text.partition(":")
    algo = None
    if sep and head.lower() in SB3_ALGORITHMS:
        algo, text = head.lower(), tail
    sb3 = SB3Policy(text, algo, normalization=normalization)
    target = Path(out) if out is not None else sb3.path.with_suffix(".safetensors")
    if target.suffix != ".safetensors":
        raise ValueError(f"--out {str(target)!r}: a policy file is named *.safetensors")
    if target.is_dir():
        raise ValueError(f"--out {str(target)!r} is a directory: give the file to write (PATH.safetensors)")
    data = policy_bytes(sb3)
    error = check_export(sb3, data)
    if not error <= EXPORT_TOLERANCE:
        raise ValueError(
            f"the exported policy differs from {str(sb3.path)!r}'s predict by {error:.3g} "
            f"(> {EXPORT_TOLERANCE:g}); not written"
        )
    target.parent.mkdir(parents=True, exist_ok=True)
    atomic_write(target, lambda fh: fh.write(data), mode="wb")
    return target
