"""Bad inputs at the boundary: each raises ValueError/TypeError naming the argument, and leaves the
environment usable."""

from __future__ import annotations

import numpy as np
import pytest

import spherical_gym
from spherical_gym import EnvConfig, SphericalActuatorEnv, SphericalVectorEnv, _native, make_config, plant

BAD_ACTIONS = [
    pytest.param(
        np.zeros(2, np.float32), ValueError, r"`action` must have shape \(3,\), got shape \(2,\)", id="short"
    ),
    pytest.param(np.zeros((1, 3), np.float32), ValueError, r"shape \(3,\)", id="2d"),
    pytest.param(np.zeros(4), ValueError, "shape", id="long"),
    pytest.param(np.array(["a", "b", "c"]), TypeError, "`action` must be a real numeric array", id="strings"),
    pytest.param("abc", TypeError, "`action`", id="str"),
    pytest.param(np.array([0.0, None, 0.0], dtype=object), TypeError, "dtype object", id="object"),
    pytest.param(None, TypeError, "`action`", id="none"),
    pytest.param(np.array([True, False, True]), TypeError, "dtype", id="bool"),
    pytest.param(np.array([1j, 0, 0]), TypeError, "dtype", id="complex"),
    pytest.param([[0, 0], [0]], ValueError, "`action` could not be read", id="ragged"),
    pytest.param(
        np.array([np.nan, 0, 0], np.float32),
        ValueError,
        r"`action` must be finite, got NaN at index \[0\]",
        id="nan",
    ),
    pytest.param(np.array([0, np.inf, 0]), ValueError, r"finite, got inf at index \[1\]", id="inf"),
    pytest.param(
        np.array([0, 0, -1.5], np.float32),
        ValueError,
        r"`action` must lie in \[-1, 1\].*action_clip=True",
        id="out-of-range",
    ),
]


@pytest.mark.parametrize("action, error, message", BAD_ACTIONS)
def test_bad_action_single_env(action, error, message):
    env = SphericalActuatorEnv(scenario="nominal")
    env.reset(seed=0)
    reference = SphericalActuatorEnv(scenario="nominal")
    reference.reset(seed=0)
    with pytest.raises(error, match=message):
        env.step(action)
    # nothing was stepped: the environment continues exactly like an untouched one
    good = np.array([0.1, -0.2, 0.3], np.float32)
    np.testing.assert_array_equal(env.step(good)[0], reference.step(good)[0])


def test_valid_action_types_are_accepted():
    env = SphericalActuatorEnv(scenario="nominal")
    env.reset(seed=0)
    for action in (
        [0.1, 0.0, -0.1],
        (0, 0, 0),
        np.array([1, 0, -1], np.int64),
        np.zeros(3, np.float16),
        np.zeros(6)[::2],
    ):
        env.step(action)


def test_action_clip_clips_instead_of_raising():
    clip = SphericalActuatorEnv(scenario="nominal", action_clip=True)
    plain = SphericalActuatorEnv(scenario="nominal")
    clip.reset(seed=0)
    plain.reset(seed=0)
    a = clip.step(np.array([2.0, -3.0, 0.5], np.float32))
    b = plain.step(np.array([1.0, -1.0, 0.5], np.float32))
    np.testing.assert_array_equal(a[0], b[0])
    with pytest.raises(ValueError, match="finite"):
        clip.step(np.array([np.nan, 0, 0]))


@pytest.mark.parametrize(
    "actions, error, message",
    [
        (np.zeros((3, 3), np.float32), ValueError, r"`actions` must have shape \(4, 3\), got shape \(3, 3\)"),
        (np.zeros(12, np.float32), ValueError, r"shape \(4, 3\)"),
        (np.full((4, 3), "x"), TypeError, "`actions` must be a real numeric array"),
        (np.full((4, 3), np.nan), ValueError, r"`actions` must be finite, got NaN at index \[0, 0\]"),
        (
            np.pad(np.zeros((4, 2)), ((0, 0), (0, 1)), constant_values=1.01),
            ValueError,
            r"`actions` must lie in \[-1, 1\], got 1.01 at index \[0, 2\]",
        ),
    ],
)
def test_bad_actions_vector_env(actions, error, message):
    venv = SphericalVectorEnv(4, scenario="nominal")
    venv.reset(seed=0)
    with pytest.raises(error, match=message):
        venv.step(actions)
    venv.step(np.zeros((4, 3), np.float32))


def test_bad_offsets_native_batch():
    batch = _native.BatchEnv(EnvConfig.preset("nominal"), 2)
    with pytest.raises(ValueError, match="`offsets` must be finite"):
        batch.step(np.zeros((2, 3)), np.array([[0, 0, np.inf], [0, 0, 0]]))
    with pytest.raises(ValueError, match=r"`offsets` must have shape \(2, 3\)"):
        batch.step(np.zeros((2, 3)), np.zeros(3))
    batch.step(np.zeros((2, 3)), np.ones((2, 3)))


def test_native_constructor_arguments():
    cfg = EnvConfig.preset("nominal")
    with pytest.raises(ValueError, match="`n` = 0"):
        _native.BatchEnv(cfg, 0)
    with pytest.raises(ValueError, match="autoreset_mode"):
        _native.BatchEnv(cfg, 2, autoreset_mode="sometimes")
    with pytest.raises(ValueError, match="`threads` = 5000"):
        _native.BatchEnv(cfg, 2, threads=5000)
    with pytest.raises(ValueError, match="`action_scale`"):
        _native.Env(cfg, action_scale=0.0)
    with pytest.raises(ValueError, match="`index` = 5"):
        _native.BatchEnv(cfg, 2).reset_one(5)
    with pytest.raises(OverflowError):
        _native.Env(cfg, seed=-1)


def test_unknown_names_list_valid_ones():
    with pytest.raises(ValueError, match="nominal, uncertain, disturbed, noisy, stress"):
        make_config("calm")
    with pytest.raises(ValueError, match="nominal, uncertain, disturbed, noisy, stress"):
        SphericalActuatorEnv(scenario="calm")
    with pytest.raises(ValueError, match="multi_sine, steps, cone, lissajous, aggressive, constant"):
        make_config(trajectory="zigzag")
    with pytest.raises(ValueError, match="nominal, uncertain"):
        EnvConfig.preset("calm")
    with pytest.raises(ValueError, match="next_step, same_step, disabled"):
        SphericalVectorEnv(2, autoreset_mode="sometimes")


@pytest.mark.parametrize(
    "kwargs, error, message",
    [
        ({"dt": -1}, ValueError, r"invalid `dt_s` = -1: allowed finite, in \[1e-6, 0.1\] s"),
        ({"dt": float("nan")}, ValueError, "`dt_s` = nan"),
        ({"dt": "fast"}, TypeError, "`dt` must be a real number"),
        ({"substeps": 0}, ValueError, "`substeps` = 0"),
        ({"substeps": 2.5}, TypeError, "`substeps` must be an int"),
        ({"horizon": -5}, ValueError, "`horizon_steps` = -5"),
        ({"horizon": 0}, ValueError, "`horizon_steps` = 0"),
        ({"reward_weights": {"tracking": -1.0}}, ValueError, "`reward.tracking` = -1"),
        ({"reward_weights": {"speed": 1.0}}, ValueError, "unknown `reward_weights` keys.*tracking"),
        ({"observation_scales": {"angle_rad": 0.0}}, ValueError, "`observation.angle_rad` = 0"),
        ({"overrides": {"scenario": {"friction_scale": [2.0, 1.0]}}}, ValueError, "scenario.friction_scale"),
        ({"overrides": {"scenario": {"bogus": 1}}}, ValueError, "unknown configuration key 'scenario.bogus'"),
        ({"overrides": {"workspace_beta_rad": 2.0}}, ValueError, "`workspace_beta_rad` = 2"),
        ({"overrides": {"max_rate_rad_s": float("inf")}}, ValueError, "`max_rate_rad_s` = inf"),
        (
            {"trajectory": {"kind": "cone", "half_angle_rad": 5.0, "frequency_hz": 0.5}},
            ValueError,
            "trajectory.half_angle_rad",
        ),
        ({"trajectory": 3}, TypeError, "`trajectory` must be a preset name or a dict"),
    ],
)
def test_invalid_config_values_name_the_field(kwargs, error, message):
    with pytest.raises(error, match=message):
        make_config("uncertain", **kwargs)
    with pytest.raises(error, match=message):
        SphericalActuatorEnv(**kwargs)


def test_invalid_json_config():
    with pytest.raises(ValueError, match="config"):
        EnvConfig.from_json("{not json")
    bad = make_config().to_json().replace('"dt_s": 0.001', '"dt_s": -1.0')
    with pytest.raises(ValueError, match="dt_s"):
        EnvConfig.from_json(bad)
    with pytest.raises(TypeError, match="`config` must be"):
        SphericalActuatorEnv(config=3.0)


def test_trajectory_dicts_and_aggressive_limits():
    cfg = make_config("nominal", trajectory={"kind": "constant", "q_rad": [0.1, 0.2, 0.0]})
    assert cfg.trajectory == "constant"
    cfg = make_config("nominal", trajectory={"amplitude_scale": [1.0, 1.0]})
    assert cfg.trajectory == "multi_sine"
    cfg = make_config("uncertain", trajectory="aggressive")
    assert spherical_gym.config.config_to_dict(cfg)["trajectory_limits"]["rate_rad_s"] >= 8.0


def test_plant_bad_inputs():
    with pytest.raises(ValueError, match=r"`q` must have shape \(3,\)"):
        plant.mass_matrix([0.0, 0.0])
    with pytest.raises(TypeError, match="`q`"):
        plant.mass_matrix(["a", "b", "c"])
    with pytest.raises(ValueError, match="`q` must be finite"):
        plant.mass_matrix([0.0, np.nan, 0.0])
    with pytest.raises(ValueError, match=r"inertia\.izz"):
        plant.mass_matrix([0.0, 0.0, 0.0], inertia=[1e-3, 1e-3, -1.0])
    with pytest.raises(ValueError, match="`qd` must have the same shape as `q`"):
        plant.velocity_term(np.zeros((2, 3)), np.zeros(3))
    with pytest.raises(ValueError, match=r"`torques` must have shape \(T, 3\)"):
        plant.simulate(np.zeros(3), np.zeros(3), np.zeros(3), 1e-3)
    with pytest.raises(ValueError, match=r"`dt` = -0\.001"):
        plant.simulate(np.zeros(3), np.zeros(3), np.zeros((2, 3)), -1e-3)
    with pytest.raises(ValueError, match="`substeps` = 0"):
        plant.simulate(np.zeros(3), np.zeros(3), np.zeros((2, 3)), 1e-3, substeps=0)
    with pytest.raises(ValueError, match="params_json"):
        plant.simulate(np.zeros(3), np.zeros(3), np.zeros((2, 3)), 1e-3, params={"inertia": 1})
    with pytest.raises(ValueError, match=r"`disturbance` must have shape \(2, 3\)"):
        plant.simulate(np.zeros(3), np.zeros(3), np.zeros((2, 3)), 1e-3, disturbance=np.zeros((3, 3)))


def test_reset_arguments():
    env = SphericalActuatorEnv()
    with pytest.raises(ValueError, match="unknown reset options"):
        env.reset(options={"difficulty": 3})
    venv = SphericalVectorEnv(3)
    with pytest.raises(ValueError, match="3 entries"):
        venv.reset(seed=[1, 2])
    with pytest.raises(ValueError, match="reset_mask"):
        venv.reset(options={"reset_mask": np.ones(2, bool)})
    env.reset(seed=0)
    venv.reset(seed=0)


def _edited_config_json(pointer: str, value: object) -> str:
    """The ``uncertain`` preset's JSON with the value at JSON pointer ``pointer`` replaced."""
    import json

    doc = json.loads(EnvConfig.preset("uncertain").to_json())
    *parents, last = pointer.strip("/").split("/")
    node = doc
    for key in parents:
        node = node[int(key)] if isinstance(node, list) else node[key]
    if isinstance(node, list):
        node[int(last)] = value
    else:
        node[last] = value
    return json.dumps(doc)


@pytest.mark.parametrize(
    "pointer, value, message",
    [
        ("/scenario/friction_scale/0", "abc", 'scenario.friction_scale[0]: expected a number, got "abc"'),
        ("/scenario/nominal/inertia/ixx", True, "scenario.nominal.inertia.ixx: expected a number, got true"),
        (
            "/trajectory/amplitude_rad",
            "x",
            'trajectory.amplitude_rad: expected an array of 3 elements, got "x"',
        ),
        ("/horizon_steps", -5, "invalid `horizon_steps` = -5: allowed an integer in [1, 100000000]"),
        (
            "/horizon_steps",
            5_000_000_000,
            "invalid `horizon_steps` = 5000000000: allowed an integer in [1, 100000000]",
        ),
        ("/horizon_steps", 2.5, "horizon_steps: expected an integer in [1, 100000000], got 2.5"),
        ("/dt_s", 1e300, "invalid `dt_s` = 1e300: allowed finite, in [1e-6, 0.1] s"),
        (
            "/scenario/inertia_scale/1",
            [1e300, 2.0],
            "invalid `scenario.inertia_scale[1]` = [1e300, 2]: "
            "allowed [min, max] with 0.1 <= min <= max <= 10",
        ),
    ],
)
def test_json_config_errors_name_the_dotted_field(pointer, value, message):
    with pytest.raises(ValueError) as info:
        EnvConfig.from_json(_edited_config_json(pointer, value))
    assert str(info.value) == message


def test_json_config_unknown_and_missing_fields():
    unknown = r"^unknown field `scenario\.bogus`: allowed one of: name, nominal, "
    with pytest.raises(ValueError, match=unknown):
        EnvConfig.from_json(_edited_config_json("/scenario/bogus", 1))
    with pytest.raises(ValueError, match=r"^missing field `scenario` \(required: it has no default\)$"):
        EnvConfig.from_json('{"dt_s": 0.001}')


def test_huge_thread_counts_name_the_argument():
    cfg = EnvConfig.preset("nominal")
    allowed = r"allowed an integer in \[0, 1024\] \(0 = every core, 1 = the calling thread\)"
    for make in (
        lambda t: _native.BatchEnv(cfg, 2, threads=t),
        lambda t: _native.ControllerBatch(_native.ControllerSpec.preset("smc"), cfg, 2, threads=t),
    ):
        with pytest.raises(ValueError, match=rf"^invalid `threads` = 1025: {allowed}$"):
            make(1025)
        with pytest.raises(ValueError, match=rf"^invalid `threads` = {2**64 - 1}: {allowed}$"):
            make(2**64 - 1)
        with pytest.raises(OverflowError):
            make(2**64)


_POOL_FAILURE_SCRIPT = """
import resource
import sys
from spherical_gym import _native

cfg = _native.EnvConfig.preset("nominal")
controllers = _native.ControllerBatch(_native.ControllerSpec.preset("smc"), cfg, 100, threads=512)
obs = _native.BatchEnv(cfg, 100).reset()
calls = {
    "BatchEnv": lambda: _native.BatchEnv(cfg, 4, threads=512),
    "ControllerBatch.act": lambda: controllers.act(obs),  # builds its pool on the first call
}
# Leave no address space for 512 thread stacks: the pool cannot start its threads.
with open("/proc/self/status") as status:
    vm_kib = next(int(line.split()[1]) for line in status if line.startswith("VmSize:"))
limit = (vm_kib + 16 * 1024) * 1024
resource.setrlimit(resource.RLIMIT_AS, (limit, limit))
try:
    calls[sys.argv[1]]()
    print("no error")
except BaseException as e:  # a Rust panic would arrive as a PanicException (a BaseException)
    print(type(e).__name__, e)
"""


@pytest.mark.parametrize("call", ["BatchEnv", "ControllerBatch.act"])
def test_a_thread_pool_that_cannot_start_is_a_runtime_error(call):
    import subprocess
    import sys

    command = [sys.executable, "-c", _POOL_FAILURE_SCRIPT, call]
    out = subprocess.run(command, capture_output=True, text=True, timeout=120, check=False)
    assert out.stdout.startswith("RuntimeError could not start a pool of 512 threads (`threads` = 512): "), (
        out.stdout + out.stderr
    )
    assert "pass fewer threads" in out.stdout


_HORIZON_RANGE = r"an integer in \[1, 100000000\]"


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"horizon": 10**10}, rf"invalid `horizon_steps` = 10000000000: allowed {_HORIZON_RANGE}"),
        ({"horizon": -5}, rf"invalid `horizon_steps` = -5: allowed {_HORIZON_RANGE}"),
        ({"substeps": 2**40}, r"invalid `substeps` = 1099511627776: allowed an integer in \[1, 1000\]"),
    ],
)
def test_integer_settings_state_the_validated_range(kwargs, message):
    with pytest.raises(ValueError, match=f"^{message}$"):
        make_config("nominal", **kwargs)
