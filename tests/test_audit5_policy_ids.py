"""Regression tests of the fifth audit, item 3: a policy's id hashes the bytes that were loaded.

The files were read twice (once to load, once to hash): a file replaced between the reads gave
an id describing another file than the one evaluated. Each test replaces the files on disk right
after their first read and checks the id (and the loaded policy) are those of the first content.
"""

from __future__ import annotations

import builtins
import hashlib
import io
import json
import shutil
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from spherical_gym import _native
from spherical_gym.evaluation.policies import SafetensorsPolicy, SB3Policy

MODELS = Path(__file__).resolve().parents[1] / "training" / "models"


def _sha16(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()[:16]


def _obs() -> np.ndarray:
    return np.random.default_rng(0).normal(0.0, 0.5, size=(4, 26)).astype(np.float32)


def test_safetensors_id_is_the_hash_of_the_loaded_bytes(tmp_path: Path, monkeypatch: pytest.MonkeyPatch):
    first, second = MODELS / "ppo.safetensors", MODELS / "sac.safetensors"
    path = tmp_path / "p.safetensors"
    shutil.copyfile(first, path)
    real = _native.PolicyFile

    class Replacing:
        """PolicyFile whose loaders replace the file on disk once they have read it."""

        @staticmethod
        def load(p: str) -> Any:
            out = real.load(p)
            shutil.copyfile(second, path)
            return out

        @staticmethod
        def from_bytes(data: bytes, *args: Any, **kwargs: Any) -> Any:
            out = real.from_bytes(data, *args, **kwargs)
            shutil.copyfile(second, path)
            return out

    monkeypatch.setattr(_native, "PolicyFile", Replacing)
    policy = SafetensorsPolicy(path)
    monkeypatch.undo()
    assert _sha16(path) == _sha16(second)  # the file was replaced
    assert policy.digest == _sha16(first)
    assert policy.id == f"safetensors:p.safetensors:{_sha16(first)}"
    assert policy.sha256 == hashlib.sha256(first.read_bytes()).hexdigest()
    np.testing.assert_array_equal(policy.native.predict(_obs()), real.load(str(first)).predict(_obs()))


def test_safetensors_errors_still_name_the_file(tmp_path: Path):
    bad = tmp_path / "bad.safetensors"
    bad.write_bytes(b"not a safetensors file")
    with pytest.raises(ValueError, match=r'"[^"]*bad\.safetensors"'):
        SafetensorsPolicy(bad)


def _copy_sb3(stem: str, tmp_path: Path) -> dict[str, Path]:
    names = {"model": f"{stem}.zip", "stats": f"{stem}_vecnormalize.pkl", "sidecar": f"{stem}.json"}
    out = {}
    for kind, name in names.items():
        out[kind] = tmp_path / ("m" + name[len(stem) :])
        shutil.copyfile(MODELS / name, out[kind])
    return out


@pytest.mark.parametrize("algo", ["ppo", None])
def test_sb3_id_is_the_hash_of_the_loaded_bytes(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, algo: str | None
):
    reference_dir, work = tmp_path / "reference", tmp_path / "work"
    reference_dir.mkdir()
    work.mkdir()
    reference = SB3Policy(_copy_sb3("ppo", reference_dir)["model"], algo="ppo")
    files = _copy_sb3("ppo", work)
    originals = {kind: p.read_bytes() for kind, p in files.items()}
    others = {
        kind: (MODELS / name).read_bytes()
        for kind, name in {
            "model": "ppo_native.zip",
            "stats": "ppo_native_vecnormalize.pkl",
            "sidecar": "ppo_native.json",
        }.items()
    }
    by_path = {str(p): kind for kind, p in files.items()}
    opened: dict[str, int] = {}
    real_open = io.open

    def replacing_open(file: Any, mode: str = "r", *args: Any, **kwargs: Any) -> Any:
        """Opens as usual; after the first read of a policy file, replaces it on disk."""
        kind = by_path.get(str(file)) if isinstance(file, str | Path) else None
        if kind is None or "w" in mode or "a" in mode:
            return real_open(file, mode, *args, **kwargs)
        opened[kind] = opened.get(kind, 0) + 1
        handle = real_open(file, mode, *args, **kwargs)
        if opened[kind] == 1:
            content = handle.read()
            handle.close()
            files[kind].write_bytes(others[kind])
            return io.BytesIO(content) if "b" in mode else io.StringIO(content)
        return handle

    monkeypatch.setattr(io, "open", replacing_open)
    monkeypatch.setattr(builtins, "open", replacing_open)
    policy = SB3Policy(files["model"], algo=algo)
    monkeypatch.undo()
    assert {kind: p.read_bytes() for kind, p in files.items()} == others  # every file was replaced
    assert opened == {"model": 1, "stats": 1, "sidecar": 1}
    want = "+".join(hashlib.sha256(originals[k]).hexdigest()[:16] for k in ("model", "stats", "sidecar"))
    assert policy.id == f"sb3:ppo:m.zip:{want}"
    # What was loaded is the first content: the model, its statistics and its sidecar.
    assert policy.action_repeat == reference.action_repeat == 10
    np.testing.assert_array_equal(
        policy.act(_obs(), np.ones(4, bool)), reference.act(_obs(), np.ones(4, bool))
    )
    # An export records the hashes of those bytes too, not of the replaced files.
    from spherical_gym.evaluation.export import policy_bytes

    source = json.loads(_native.PolicyFile.from_bytes(policy_bytes(policy)).metadata["source"])
    for kind, key in (("model", "model"), ("stats", "vecnormalize"), ("sidecar", "sidecar")):
        assert source[f"{key}_sha256"] == hashlib.sha256(originals[kind]).hexdigest()
