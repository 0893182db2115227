"""The leaderboard on a Ray cluster: each (policy, suite, episode group) unit is one Ray task.

    spherical-gym leaderboard --policy smc --policy agent.safetensors --ray local
    spherical-gym leaderboard --suite all --ray auto          # the cluster of `ray start`
    spherical-gym leaderboard --ray ray://head:10001          # Ray Client

A unit is the episodes of one (scenario, trajectory) group of a suite, the group that shares one
environment configuration (4 units of 8 episodes per leaderboard suite). Each task runs
:func:`spherical_gym.evaluation.runner.evaluate_group`, the function the local run calls for the
same group, so the rows are the same bit for bit; the figures' traces are one task per (policy,
suite) running :func:`~spherical_gym.evaluation.runner.record_trace`. The driver decides what is
cached, collects the rows, and merges and writes ``results.json``, the tables, the figures and
the page exactly as the local run does (:func:`spherical_gym.evaluation.leaderboard.run_leaderboard`).

How a policy reaches the workers (:class:`PolicyPayload`): built-in controllers as their name and
gains, ``module:callable`` policies as their target (the module must be importable on every node),
policy files **as their bytes**, put once into Ray's object store: a worker writes them under the
same file name into a temporary directory and loads them there, so no shared filesystem is
needed. A worker checks that the policy it rebuilt has the driver's id (the id holds the file's
digest), so a unit can never be scored for another policy. Other :class:`Policy` objects (made in
Python, not from a CLI string) travel pickled by Ray.

A worker that dies (killed, out of memory, node lost) fails its task, which Ray re-runs
(``max_retries`` = :data:`MAX_RETRIES`); the driver keeps one result per unit, so no row is lost
or duplicated. An exception in the unit itself (a bad policy file) is not retried: it is the
command's error.
"""

from __future__ import annotations

import os
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from spherical_gym.evaluation.policies import (
    BuiltinPolicy,
    CallablePolicy,
    Policy,
    SafetensorsPolicy,
    SB3Policy,
)
from spherical_gym.evaluation.suites import Suite

__all__ = [
    "CRASH_ONCE_ENV",
    "MAX_RETRIES",
    "PolicyPayload",
    "RayEvaluator",
    "connect",
    "ray_available",
]

#: Times Ray re-runs a unit whose worker died before it fails the run.
MAX_RETRIES = 3

#: Test hook: when this variable names an existing file, the first worker that renames it away
#: (to ``NAME.fired``) exits at once in its unit, as a killed worker would; the file system makes
#: exactly one worker win. Used by tests/test_ray.py to check that killed units are retried.
CRASH_ONCE_ENV = "SPHERICAL_GYM_RAY_CRASH_ONCE"

_INSTALL_HINT = "the ray extra is not installed: pip install 'spherical-gym[ray]'"


def ray_available() -> bool:
    """Whether Ray can be imported (the ``ray`` extra is installed)."""
    try:
        import ray  # noqa: F401
    except ImportError:
        return False
    return True


def connect(address: str | None, num_cpus: int | None = None, quiet: bool = False) -> None:
    """Connects this process to a Ray cluster, unless it is connected already.

    Args:
        address: ``local`` starts a new local cluster; ``auto`` joins the cluster started with
            ``ray start`` on this machine; ``HOST:PORT`` or ``ray://HOST:PORT`` joins that one;
            None does what ``ray.init()`` does (``RAY_ADDRESS``, else a running local cluster,
            else a new one).
        num_cpus: CPUs of a new local cluster (None: all cores); not allowed when joining one.
        quiet: do not show the workers' output (their logs stay in the cluster's log files).

    Raises:
        ValueError: Ray is not installed, ``num_cpus`` is given with a remote address, or the
            cluster cannot be reached (the message names the address).
    """
    if not ray_available():
        raise ValueError(f"--ray: {_INSTALL_HINT}")
    import ray

    if ray.is_initialized():
        return
    joining = address not in (None, "local")
    if joining and num_cpus is not None:
        raise ValueError(f"--ray-cpus sets the size of a new local cluster; not allowed with --ray {address}")
    try:
        ray.init(
            address=address,
            num_cpus=num_cpus,
            include_dashboard=False,
            logging_level="warning",
            configure_logging=True,
            log_to_driver=not quiet,
        )
    except (ConnectionError, RuntimeError, ValueError) as err:
        raise ValueError(f"--ray {address or ''}: cannot connect to a Ray cluster: {err}") from None


@dataclass(frozen=True)
class PolicyPayload:
    """What a worker needs to rebuild a policy: a kind, plain arguments and file contents.

    Attributes:
        policy_id: the driver's :attr:`Policy.id`; the worker's rebuilt policy must have it.
        kind: ``builtin``, ``callable``, ``safetensors``, ``sb3`` or ``object``.
        args: the constructor's plain arguments (name and gains, target, algorithm and
            normalization).
        files: file name → bytes of the policy's files (the model and what lies beside it).
        obj: the policy itself, for kind ``object`` (pickled by Ray).
    """

    policy_id: str
    kind: str
    args: dict[str, Any] = field(default_factory=dict)
    files: dict[str, bytes] = field(default_factory=dict)
    obj: Any = None

    @classmethod
    def of(cls, policy: Policy) -> PolicyPayload:
        """The payload of a policy (reads its files now, on the driver)."""
        if isinstance(policy, BuiltinPolicy):
            return cls(policy.id, "builtin", {"name": policy.name, "gains": policy.gains})
        if isinstance(policy, CallablePolicy):
            return cls(policy.id, "callable", {"target": policy.id.split(":", 1)[1].rsplit(":", 1)[0]})
        if isinstance(policy, SafetensorsPolicy):
            return cls(policy.id, "safetensors", {"name": policy.path.name}, _read(policy.path))
        if isinstance(policy, SB3Policy):
            files = _read(policy.path, policy.sidecar_path, policy.stats_path)
            args = {
                "name": policy.path.name,
                "algo": policy.algo,
                "normalization": not policy.vecnormalize_skipped,
            }
            return cls(policy.id, "sb3", args, files)
        return cls(policy.id, "object", obj=policy)

    def build(self, workdir: Path) -> Policy:
        """Rebuilds the policy (files written into ``workdir``).

        Raises:
            ValueError: the rebuilt policy's id is not the driver's (another file, another
                callable source, another package version on the worker).
        """
        if self.kind == "object":
            return self.obj
        for name, data in self.files.items():
            (workdir / name).write_bytes(data)
        policy: Policy
        if self.kind == "builtin":
            policy = BuiltinPolicy(self.args["name"], self.args["gains"])
        elif self.kind == "callable":
            policy = CallablePolicy(self.args["target"])
        elif self.kind == "safetensors":
            policy = SafetensorsPolicy(workdir / self.args["name"])
        elif self.kind == "sb3":
            policy = SB3Policy(
                workdir / self.args["name"], self.args["algo"], normalization=self.args["normalization"]
            )
        else:
            raise ValueError(f"unknown policy payload kind {self.kind!r}")
        if policy.id != self.policy_id:
            raise ValueError(
                f"policy {self.policy_id!r} rebuilt on a Ray worker as {policy.id!r}: the worker has "
                "another version of it (its module, or the spherical-gym package)"
            )
        return policy


def _read(*paths: Path | None) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in paths if p is not None}


# Policies rebuilt in this worker process, by id: the units of one policy that land on the same
# worker load its files once.
_WORKER_POLICIES: dict[str, Policy] = {}
_WORKER_DIRS: list[tempfile.TemporaryDirectory] = []


def _worker_policy(payload: PolicyPayload) -> Policy:
    policy = _WORKER_POLICIES.get(payload.policy_id)
    if policy is None:
        workdir = tempfile.TemporaryDirectory(prefix="spherical-gym-policy-")
        _WORKER_DIRS.append(workdir)
        policy = payload.build(Path(workdir.name))
        _WORKER_POLICIES[payload.policy_id] = policy
    return policy


def _maybe_crash() -> None:
    marker = os.environ.get(CRASH_ONCE_ENV)
    if not marker:
        return
    try:
        os.rename(marker, marker + ".fired")
    except FileNotFoundError:
        return
    os._exit(1)


def _unit(payload: PolicyPayload, suite: Suite, scenario: str, trajectory: str, threads: int) -> list[dict]:
    """One unit on a worker: the rows of one episode group (the local run's function)."""
    from spherical_gym.evaluation.runner import evaluate_group

    _maybe_crash()
    return evaluate_group(_worker_policy(payload), suite, scenario, trajectory, threads=threads)


def _trace(payload: PolicyPayload, suite: Suite) -> dict[str, np.ndarray]:
    """The first episode's trace of a (policy, suite) on a worker (the local run's function)."""
    from spherical_gym.evaluation.runner import record_trace

    _maybe_crash()
    return record_trace(_worker_policy(payload), suite, suite.episodes[0])


def _cause(err: BaseException) -> str:
    cause = getattr(err, "cause", None)
    return f"{type(cause).__name__}: {cause}" if cause is not None else str(err).splitlines()[-1]


class RayEvaluator:
    """Evaluates leaderboard work on a Ray cluster (the ``evaluate`` of ``run_leaderboard``).

    Args:
        threads: CPUs (and native threads) each unit asks for, at least 1.
    """

    def __init__(self, threads: int = 1) -> None:
        if not ray_available():
            raise ValueError(f"--ray: {_INSTALL_HINT}")
        self.threads = max(1, threads)

    def __call__(
        self, todo: list[tuple[Policy, Suite]], figures: bool, progress: bool
    ) -> tuple[dict[tuple[str, str], dict[str, Any]], dict[str, dict[str, np.ndarray]]]:
        """Runs every unit of ``todo`` (pairs not cached); returns (new runs, new traces).

        Raises:
            ValueError: a unit failed with an error (not a lost worker), e.g. an invalid policy.
        """
        import ray
        from ray.exceptions import RayError, RayTaskError
        from tqdm.auto import tqdm

        unit_task = ray.remote(max_retries=MAX_RETRIES, retry_exceptions=False)(_unit)
        trace_task = ray.remote(max_retries=MAX_RETRIES, retry_exceptions=False)(_trace)
        payloads: dict[str, Any] = {}
        pending: dict[Any, tuple[str, Any]] = {}  # ref → ("unit", (pid, suite, group)) or ("trace", ...)
        for policy, suite in todo:
            if policy.id not in payloads:
                payloads[policy.id] = ray.put(PolicyPayload.of(policy))
            ref_payload = payloads[policy.id]
            for scenario, trajectory in suite.groups():
                ref = unit_task.options(num_cpus=self.threads).remote(
                    ref_payload, suite, scenario, trajectory, self.threads
                )
                pending[ref] = ("unit", (policy.id, suite.name, scenario, trajectory))
            if figures:
                pending[trace_task.options(num_cpus=1).remote(ref_payload, suite)] = (
                    "trace",
                    (policy.id, suite.name),
                )
        rows: dict[tuple[str, str], dict[tuple[str, str, int], dict]] = {}
        traces: dict[str, dict[str, np.ndarray]] = {}
        waiting = list(pending)
        try:
            with tqdm(total=len(waiting), disable=not progress, unit="unit", desc="leaderboard (ray)") as bar:
                while waiting:
                    done, waiting = ray.wait(waiting, num_returns=min(len(waiting), 16), timeout=1.0)
                    for ref in done:
                        kind, key = pending[ref]
                        try:
                            result = ray.get(ref)
                        except RayTaskError as err:
                            raise ValueError(f"{kind} {key} failed on a Ray worker: {_cause(err)}") from None
                        except RayError as err:
                            lost = f"lost {MAX_RETRIES + 1} times on the Ray cluster"
                            raise ValueError(f"{kind} {key} was {lost}: {_cause(err)}") from None
                        if kind == "trace":
                            traces[f"{key[0]}|{key[1]}"] = result
                        else:
                            pid, suite_name, scenario, trajectory = key
                            group = rows.setdefault((pid, suite_name), {})
                            for row in result:
                                group[(scenario, trajectory, row["seed"])] = row
                        bar.update(1)
        except BaseException:
            for ref in waiting:
                ray.cancel(ref, force=True)
            raise
        return _assemble(todo, rows, traces)


def _assemble(
    todo: list[tuple[Policy, Suite]],
    rows: dict[tuple[str, str], dict[tuple[str, str, int], dict]],
    traces: dict[str, dict[str, np.ndarray]],
) -> tuple[dict[tuple[str, str], dict[str, Any]], dict[str, dict[str, np.ndarray]]]:
    """Runs in ``todo`` order (the local run's), each with its episodes in suite order."""
    from spherical_gym.evaluation.runner import order_rows

    new_runs: dict[tuple[str, str], dict[str, Any]] = {}
    new_traces: dict[str, dict[str, np.ndarray]] = {}
    for policy, suite in todo:
        new_runs[(policy.id, suite.name)] = {
            "policy": policy.id,
            "suite": suite.name,
            "suite_digest": suite.digest,
            "episodes": order_rows(suite, rows[(policy.id, suite.name)]),
        }
        key = f"{policy.id}|{suite.name}"
        if key in traces:
            new_traces[key] = traces[key]
    return new_runs, new_traces
