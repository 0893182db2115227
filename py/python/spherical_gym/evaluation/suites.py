"""Frozen, versioned evaluation suites (docs/design.md#evaluation-protocol, docs/evaluation.md).

A suite is a fixed list of episodes ``(scenario preset, trajectory preset, seed)`` with a fixed
horizon, simulated by a fixed physics version (``spherical_gym._native.PHYSICS_VERSION``: the
integration scheme, random streams and math functions). Its definition never changes once
released: a change is a new version (``-v2``). Every suite has a content hash over its full
definition, the resolved environment configurations and the physics version; results carry it, so
a cached row can never be mistaken for a row of a different definition or physics.

Suites of an older physics version stay listed as *superseded* (``spherical-gym suites --all``)
with the digest they were released with, so old results files can still be identified; they can no
longer be evaluated, since this package simulates only the current physics.

- ``*-v1`` (physics 1): fixed-step RK4, superseded by ``*-v4``;
- ``*-v2`` (physics 2): stiffness-bounded RK4 substeps and the exact actuator lag (docs/physics.md),
  the same episodes and seeds as v1, superseded by ``*-v4``;
- ``*-v3`` (physics 3): the integrator of v2 on the SIMD lanes kernel: fdlibm/Cephes sin, cos,
  exp and tanh (within 1–2 ulp of libm), the explicit inverse of the mass matrix instead of its
  Cholesky factor (docs/physics.md), the same episodes and seeds (results move in the last bits),
  superseded by ``*-v4``;
- ``*-v4`` (physics 4): the scheme of v3 with fused multiply-adds in the math functions'
  polynomials and the integrator, the Coulomb term's 1/v_s as a multiplication, one division per
  tanh and a single-division Schur solve (docs/physics.md). The same episodes and seeds; results
  move in the last bits.

The seeds of the leaderboard suites and those of the validation split are disjoint ranges, so a
model selected on the validation split has never seen a leaderboard episode.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import asdict, dataclass, field

from spherical_gym._native import PHYSICS_VERSION

__all__ = [
    "SUITES",
    "SUPERSEDED_SUITES",
    "VALIDATION_SUITES",
    "Episode",
    "Suite",
    "check_runnable",
    "get_suite",
    "suite_names",
]


@dataclass(frozen=True)
class Episode:
    """One evaluation episode: a scenario preset, a trajectory preset and the reset seed."""

    scenario: str
    trajectory: str
    seed: int


@dataclass(frozen=True)
class Suite:
    """A named, versioned list of episodes evaluated at a fixed horizon and control rate."""

    name: str
    description: str
    episodes: tuple[Episode, ...]
    horizon_steps: int = 5000
    dt_s: float = 1e-3
    #: The physics version the suite is defined on (``spherical_gym._native.PHYSICS_VERSION``).
    physics_version: int = PHYSICS_VERSION
    hidden: bool = field(default=False, compare=False)
    #: The suite that replaces this one when its physics version is no longer simulated.
    superseded_by: str | None = field(default=None, compare=False)
    _digest: str | None = field(default=None, init=False, repr=False, compare=False)

    @property
    def version(self) -> str:
        """The version suffix of the name, e.g. ``"v1"``."""
        return self.name.rsplit("-", 1)[-1]

    def definition(self) -> dict:
        """The full definition as plain data (what the hash covers)."""
        return {
            "name": self.name,
            "horizon_steps": self.horizon_steps,
            "dt_s": self.dt_s,
            "episodes": [asdict(e) for e in self.episodes],
        }

    def resolved_configs(self) -> dict[str, dict]:
        """The full environment configuration of every (scenario, trajectory) group, as JSON data."""
        from spherical_gym.evaluation.runner import suite_config

        return {
            f"{scenario}/{trajectory}": json.loads(suite_config(self, scenario, trajectory).to_json())
            for scenario, trajectory in self.groups()
        }

    @property
    def digest(self) -> str:
        """SHA-256 (first 16 hex digits) of the definition and the resolved configurations.

        Covering the configurations means a change of a scenario or trajectory preset (physics
        parameters, ranges, reward, metrics constants) changes the digest too; covering the physics
        version, a change of the integrator or of the random streams does. (Physics-1 suites predate
        the field: their payload omits it, so they keep the digests they were released with.)
        """
        if self._digest is None:
            payload: dict = {"definition": self.definition(), "configs": self.resolved_configs()}
            if self.physics_version != 1:
                payload["physics_version"] = self.physics_version
            blob = json.dumps(payload, sort_keys=True, separators=(",", ":")).encode()
            object.__setattr__(self, "_digest", hashlib.sha256(blob).hexdigest()[:16])
        return self._digest

    def groups(self) -> dict[tuple[str, str], list[Episode]]:
        """Episodes grouped by (scenario, trajectory): each group shares one configuration."""
        out: dict[tuple[str, str], list[Episode]] = {}
        for ep in self.episodes:
            out.setdefault((ep.scenario, ep.trajectory), []).append(ep)
        return out


_TRAJECTORIES = ("multi_sine", "steps", "cone", "lissajous")
_EPISODES_PER_TRAJECTORY = 8

# (scenario, seed base, description, trajectories) of the leaderboard suites; every version uses
# the same episodes, so results of two versions compare episode by episode.
_LEADERBOARD = (
    ("nominal", 10_000, "The plant equals the nominal model (the paper's certain case).", _TRAJECTORIES),
    ("uncertain", 20_000, "Randomized inertia, friction, torque gain and unbalance.", _TRAJECTORIES),
    ("disturbed", 30_000, "Uncertain plant plus sinusoid, step, impulse and noise torques.", _TRAJECTORIES),
    ("noisy", 40_000, "Disturbed plus angle noise, encoder quantization, actuator lag.", _TRAJECTORIES),
    (
        "stress",
        50_000,
        "Everything at larger magnitudes with an aggressive trajectory.",
        ("aggressive", "steps", "cone", "lissajous"),
    ),
)


def _versioned(version: int, superseded_by: int | None) -> list[Suite]:
    """The leaderboard suites, their validation splits and the smoke suite of one version."""
    later = (lambda name: f"{name}-v{superseded_by}") if superseded_by else (lambda name: None)
    out = []
    for scenario, seed_base, description, trajectories in _LEADERBOARD:
        episodes = tuple(
            Episode(scenario, traj, seed_base + 100 * t + k)
            for t, traj in enumerate(trajectories)
            for k in range(_EPISODES_PER_TRAJECTORY)
        )
        name = f"{scenario}-v{version}"
        out.append(Suite(name, description, episodes, physics_version=version, superseded_by=later(scenario)))
        # Validation seeds are disjoint from the leaderboard's: [900_000, ...) against [10_000, 60_000).
        out.append(
            Suite(
                f"validation-{name}",
                f"Validation split of {name} (seeds disjoint from the leaderboard).",
                tuple(Episode(e.scenario, e.trajectory, 900_000 + (e.seed - 10_000)) for e in episodes[::4]),
                physics_version=version,
                hidden=True,
                superseded_by=later(f"validation-{scenario}"),
            )
        )
    # A two-episode, half-second suite for smoke tests of the tooling (never on the leaderboard).
    out.append(
        Suite(
            f"smoke-v{version}",
            "Tiny suite for tests of the evaluation tooling.",
            (Episode("uncertain", "multi_sine", 7), Episode("disturbed", "steps", 8)),
            horizon_steps=500,
            physics_version=version,
            hidden=True,
            superseded_by=later("smoke"),
        )
    )
    return out


_CURRENT = _versioned(4, None)
#: The leaderboard suites of the current physics.
SUITES: dict[str, Suite] = {s.name: s for s in _CURRENT if not s.hidden}
#: Their validation splits (for model selection and tuning; never on the leaderboard).
VALIDATION_SUITES: dict[str, Suite] = {s.name: s for s in _CURRENT if s.name.startswith("validation-")}
_SMOKE = next(s for s in _CURRENT if s.name.startswith("smoke-"))
#: Suites of older physics versions, listed with their released digests; not evaluable.
SUPERSEDED_SUITES: dict[str, Suite] = {s.name: s for version in (1, 2, 3) for s in _versioned(version, 4)}


def suite_names(include_hidden: bool = False, include_superseded: bool = False) -> list[str]:
    """Names of the leaderboard suites (optionally the validation, smoke and superseded suites)."""
    names = list(SUITES)
    if include_hidden:
        names += [*list(VALIDATION_SUITES), _SMOKE.name]
    if include_superseded:
        names += list(SUPERSEDED_SUITES)
    return names


def get_suite(name: str) -> Suite:
    """The suite called ``name`` (superseded suites included; see :func:`check_runnable`).

    Raises:
        ValueError: the name is unknown; the message lists the known suites.
    """
    every = {**SUITES, **VALIDATION_SUITES, _SMOKE.name: _SMOKE, **SUPERSEDED_SUITES}
    try:
        return every[name]
    except KeyError:
        current = [*SUITES, *VALIDATION_SUITES, _SMOKE.name]
        raise ValueError(f"unknown suite {name!r}; known suites: {', '.join(current)}") from None


def check_runnable(suite: Suite) -> Suite:
    """Returns ``suite`` if this package can evaluate it (its physics is the current one).

    Raises:
        ValueError: the suite is defined on another physics version; the message names its
            replacement.
    """
    if suite.physics_version != PHYSICS_VERSION:
        replacement = f"; use {suite.superseded_by}" if suite.superseded_by else ""
        raise ValueError(
            f"suite {suite.name!r} is defined on physics v{suite.physics_version}, which this version "
            f"of spherical-gym no longer simulates (it simulates physics v{PHYSICS_VERSION}){replacement}"
        )
    return suite
