"""Frozen, versioned evaluation suites (DESIGN.md section 8).

A suite is a fixed list of episodes ``(scenario preset, trajectory preset, seed)`` with a fixed
horizon. Its definition never changes once released: a change is a new version (``-v2``). Every
suite has a content hash over its full definition; results carry it, so a cached row can never be
mistaken for a row of a different definition.

The seeds of the leaderboard suites and those of the validation split are disjoint ranges, so a
model selected on the validation split has never seen a leaderboard episode.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import asdict, dataclass, field

__all__ = ["SUITES", "VALIDATION_SUITES", "Episode", "Suite", "get_suite", "suite_names"]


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
    hidden: bool = field(default=False, compare=False)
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
        parameters, ranges, reward, metrics constants) changes the digest too.
        """
        if self._digest is None:
            payload = {"definition": self.definition(), "configs": self.resolved_configs()}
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


def _suite(name: str, scenario: str, seed_base: int, description: str, trajectories=_TRAJECTORIES) -> Suite:
    episodes = tuple(
        Episode(scenario, traj, seed_base + 100 * t + k)
        for t, traj in enumerate(trajectories)
        for k in range(_EPISODES_PER_TRAJECTORY)
    )
    return Suite(name, description, episodes)


# Leaderboard seeds live in [10_000, 60_000); validation seeds in [900_000, ...).
SUITES: dict[str, Suite] = {
    s.name: s
    for s in (
        _suite(
            "nominal-v1", "nominal", 10_000, "The plant equals the nominal model (the paper's certain case)."
        ),
        _suite(
            "uncertain-v1", "uncertain", 20_000, "Randomized inertia, friction, torque gain and unbalance."
        ),
        _suite(
            "disturbed-v1",
            "disturbed",
            30_000,
            "Uncertain plant plus sinusoid, step, impulse and noise torques.",
        ),
        _suite(
            "noisy-v1", "noisy", 40_000, "Disturbed plus angle noise, encoder quantization, actuator lag."
        ),
        _suite(
            "stress-v1",
            "stress",
            50_000,
            "Everything at larger magnitudes with an aggressive trajectory.",
            ("aggressive", "steps", "cone", "lissajous"),
        ),
    )
}

VALIDATION_SUITES: dict[str, Suite] = {
    f"validation-{s.name}": Suite(
        f"validation-{s.name}",
        f"Validation split of {s.name} (seeds disjoint from the leaderboard).",
        tuple(Episode(e.scenario, e.trajectory, 900_000 + (e.seed - 10_000)) for e in s.episodes[::4]),
        s.horizon_steps,
        s.dt_s,
        hidden=True,
    )
    for s in SUITES.values()
}

# A two-episode, half-second suite for smoke tests of the tooling (never on the leaderboard).
_SMOKE = Suite(
    "smoke-v1",
    "Tiny suite for tests of the evaluation tooling.",
    (Episode("uncertain", "multi_sine", 7), Episode("disturbed", "steps", 8)),
    horizon_steps=500,
    hidden=True,
)


def suite_names(include_hidden: bool = False) -> list[str]:
    """Names of the leaderboard suites (and, optionally, the validation and smoke suites)."""
    names = list(SUITES)
    if include_hidden:
        names += [*list(VALIDATION_SUITES), _SMOKE.name]
    return names


def get_suite(name: str) -> Suite:
    """The suite called ``name``.

    Raises:
        ValueError: the name is unknown; the message lists the known suites.
    """
    every = {**SUITES, **VALIDATION_SUITES, _SMOKE.name: _SMOKE}
    try:
        return every[name]
    except KeyError:
        raise ValueError(f"unknown suite {name!r}; known suites: {', '.join(every)}") from None
