"""The Gymnasium environment of the spherical actuator (one environment, stepped in Rust)."""

from __future__ import annotations

import copy
from collections.abc import Mapping
from typing import Any, ClassVar, SupportsFloat

import gymnasium as gym
import numpy as np
from gymnasium.error import ResetNeeded

from spherical_gym import _native
from spherical_gym._common import (
    ActionOptions,
    action_space,
    native_seed,
    observation_space,
    parse_true_params,
)
from spherical_gym.config import ConfigLike
from spherical_gym.options import EnvOptions

__all__ = ["SphericalActuatorEnv"]


class SphericalActuatorEnv(gym.Env[np.ndarray, np.ndarray]):
    r"""Trajectory tracking with a three-degree-of-freedom spherical actuator.

    ## Description

    A ball-joint motor whose rotor turns about three axes (docs/design.md) must track a reference
    trajectory q_d(t) of its generalized coordinates q = (α, β, γ), intrinsic XYZ Euler angles
    (R = Rx(α)·Ry(β)·Rz(γ), home q = 0 with the shaft up), under model uncertainty, disturbances
    and sensor imperfections drawn at every reset from a scenario preset (``nominal``,
    ``uncertain``, ``disturbed``, ``noisy``, ``stress``). Everything runs in Rust (env-core).

    ## Dynamics

    The rotor with principal inertia J = diag(Ixx, Iyy, Izz) obeys (the source paper's eq. 1)

        H(q)·q̈ + B(q)·[α̇β̇, α̇γ̇, β̇γ̇]ᵀ + C(q)·[α̇², β̇², γ̇²]ᵀ = τ_a + τ_d(t) + τ_g(q) − τ_f(q̇)

    with H = EᵀJE, ω = E(q)·q̇ the body angular velocity; τ_f = b·q̇ + τc·tanh(q̇/v_s) friction,
    τ_g an optional unbalance torque, τ_d external disturbances. The actuator delivers
    τ_a = g·lag(sat(τ_cmd)) (torque-gain error g, optional first-order current loop, saturation
    at ±τ_max = 1.5 N·m per axis). Integration (physics v2): classic RK4 with a zero-order hold on
    τ_cmd over the control period dt (default 1 ms), in at least ``substeps`` substeps and as many
    more as keep the stiff friction mode stable (docs/physics.md), the lag exact at every stage.

    ## Action Space

    ``Box(-1, 1, (3,), float32)``, the normalized generalized torque a = (a_α, a_β, a_γ):

    - ``action_mode="torque"`` (default): τ_cmd = a·τ_max.
    - ``action_mode="residual"``: τ_cmd = τ_ctrl + s·a·τ_max, τ_ctrl the torque of the built-in
      ``residual_controller`` (``smc``, ``aflsmc`` (default), ``ctc`` or any controller preset, or
      a ``ControllerSpec``) computed in Rust from the current observation and clamped to ±τ_max,
      s = ``residual_scale`` (default 1). The reward and the observed previous action then see
      the applied share s·a. With a = 0 the episode is the controller's own closed loop.

    Actions must be finite and lie in [-1, 1]: out-of-range values raise ``ValueError`` unless
    ``action_clip=True`` (then they are clipped); NaN/inf always raise ``ValueError``, a wrong
    shape ``ValueError``, a non-numeric dtype or a NumPy masked array (whose mask would be
    ignored: pass ``np.ma.filled(a, value)`` or ``a.data``) ``TypeError``. A rejected action
    leaves the environment unchanged.

    ## Observation Space

    ``Box(low, high, (26,), float32)``; measured quantities (noisy, quantized, possibly delayed
    per scenario), angle differences wrapped to (−π, π]. With the default scales (argument
    ``observation_scales``, divisor of each component) and limits (workspace |β| ≤ 70°, rate
    guard 50 rad/s, trajectory limits 1 rad, 60 rad/s²):

    | index | component | unit | scaling (÷) | bound ± |
    |-------|-----------|------|-------------|---------|
    | 0-2   | tracking error e = wrap(q_m − q_d) | rad | ``angle_error_rad`` = 0.1 | π/0.1 ≈ 31.4 |
    | 3-5   | rate error ė = q̇_m − q̇_d | rad/s | ``rate_error_rad_s`` = 1 | 2·1.5·50/1 = 150 |
    | 6-7   | measured α (wrapped), β | rad | ``angle_rad`` = 1 | α: π; β: 1.5·π ≈ 4.71 |
    | 8-9   | sin γ_m, cos γ_m | – | none | 1 |
    | 10-12 | measured rates q̇_m | rad/s | ``rate_rad_s`` = 5 | 1.5·50/5 = 15 |
    | 13-14 | reference α_d (wrapped), β_d | rad | ``angle_rad`` = 1 | α_d: π; β_d: 1.5·1.0 = 1.5 |
    | 15-16 | sin γ_d, cos γ_d | – | none | 1 |
    | 17-19 | reference rates q̇_d | rad/s | ``rate_rad_s`` = 5 | 15 |
    | 20-22 | reference accelerations q̈_d | rad/s² | ``accel_rad_s2`` = 50 | 1.5·60/50 = 1.8 |
    | 23-25 | previous action a_{k−1} | – | none | 1 |

    Names: ``spherical_gym.OBS_NAMES``. The physical values are recovered by
    :meth:`decode_observation` (the documented de-scaling the reference controllers use).

    ## Rewards

    r_k = −w_e·Σᵢ(eᵢ/s_e)² − w_ė·Σᵢ(ėᵢ/s_ė)² − w_u·‖a_k‖² − w_Δ·‖a_k − a_{k−1}‖² − P·1[terminated]

    with the true (not measured) errors after the step and s_e, s_ė the observation scales. The
    terms are reported in ``info["reward_terms"]`` as ``tracking``, ``rate``, ``effort``,
    ``smoothness``, ``termination``. Weights (argument ``reward_weights``): ``tracking`` w_e = 1,
    ``rate`` w_ė = 0.01, ``effort`` w_u = 0.01, ``smoothness`` w_Δ = 0.1 (the chattering penalty),
    ``termination_penalty`` P = 100.

    ## Starting State

    At reset the true plant, disturbance, sensors and trajectory are drawn from the scenario; the
    rotor starts at q_d(0) + U[−δ_q, δ_q]³ with rate q̇_d(0) + U[−δ_v, δ_v]³ (``uncertain``:
    δ_q = 0.02 rad, δ_v = 0.05 rad/s; ``nominal``: exactly on the reference).

    ## Episode End

    Termination (``info["termination"]``): ``workspace`` (|β| beyond ``workspace_beta_rad``),
    ``rate_limit`` (a |q̇ᵢ| beyond ``max_rate_rad_s``: divergence), ``non_finite`` (NaN/inf
    state, or a rate above 1e8 rad/s, where the integration has failed; the last finite observation
    is returned). Truncation: the episode reaches its horizon
    (``horizon_steps``, default 5000 steps = 5 s). The environment truncates itself; it is
    registered without Gymnasium's ``TimeLimit``.

    ## Info

    - reset: ``true_params``: the sampled true ``plant`` (inertia, friction, torque gains, lag,
      torque limits, unbalance), ``disturbance`` and ``sensor`` parameters (never observed).
    - every step: ``reward_terms`` (dict of floats).
    - on termination: ``termination`` (str).
    - at the end of an episode: ``episode_metrics``: ``rmse_deg``, ``max_err_deg``, ``iae``,
      ``chattering``, ``hf_power``, ``energy_j``, ``saturation``, ``failed``, ``steps``
      (docs/design.md#metrics, computed in Rust on true angles and applied torques).

    ## Seeding

    ``reset(seed=s)`` reseeds the Rust generator: the same seed gives the same episode bit for bit
    (and the same as ``BatchEnv`` environment i seeded s − i). ``reset()`` continues the generator;
    the very first ``reset()`` without a seed draws the Rust seed from ``self.np_random``.

    ## Arguments

    ```python
    gymnasium.make("SphericalActuator-v0", scenario=None, config=None, trajectory=None, dt=None,
                   substeps=None, horizon=None, reward_weights=None, observation_scales=None,
                   overrides=None, action_mode="torque", residual_controller=None,
                   residual_scale=None, action_clip=False, render_mode=None, options=None)
    ```

    - ``scenario``: scenario preset (default ``uncertain``, the paper's uncertain case).
    - ``config``: a full configuration (``EnvConfig``, its JSON or dict) instead of a preset; it
      replaces a registered id's scenario (passing ``scenario`` too is an error).
    - ``trajectory``, ``dt``, ``substeps``, ``horizon``, ``reward_weights``,
      ``observation_scales``, ``overrides``: see :func:`spherical_gym.make_config`.
    - ``action_mode``, ``residual_controller``, ``residual_scale``, ``action_clip``: see Action Space.
    - ``render_mode``: ``"rgb_array"`` (an (H, W, 3) uint8 frame: 3D rotor, shaft and reference
      shaft, error and torque traces) or ``"human"`` (a matplotlib window). ``render_width``,
      ``render_height`` (pixels, integers in [16, 8192]) and ``render_window`` (steps shown in the
      traces, an integer in [1, 10⁷]) size it.
    - ``options``: an :class:`~spherical_gym.options.EnvOptions` holding every argument above
      but the render settings, instead of passing them one by one (not both).

    Every argument except the render settings is validated, and the configuration resolved, by
    :class:`~spherical_gym.options.EnvOptions` (``ValueError``/``TypeError`` naming the argument and
    what it allows); the result is ``env.options``, its configuration ``env.config``.

    ## Pickling

    Pickling keeps the options (``env.options``: configuration and action settings), the render
    settings and ``np_random``'s state; the restored environment must be ``reset()`` before
    stepping (the running episode is not kept; reset it with a seed to reproduce an episode).
    ``copy.deepcopy`` copies the exact running state, episode included.
    """

    metadata: ClassVar[dict[str, Any]] = {"render_modes": ["rgb_array", "human"], "render_fps": 30}

    def __init__(
        self,
        scenario: str | None = None,
        config: ConfigLike | None = None,
        trajectory: str | Mapping[str, Any] | None = None,
        dt: float | None = None,
        substeps: int | None = None,
        horizon: int | None = None,
        reward_weights: Mapping[str, float] | None = None,
        observation_scales: Mapping[str, float] | None = None,
        overrides: Mapping[str, Any] | None = None,
        action_mode: str = "torque",
        residual_controller: str | _native.ControllerSpec | None = None,
        residual_scale: float | None = None,
        action_clip: bool = False,
        render_mode: str | None = None,
        render_width: int = 720,
        render_height: int = 480,
        render_window: int = 1000,
        options: EnvOptions | None = None,
    ) -> None:
        #: The validated options (configuration and action settings) of this environment.
        self.options: EnvOptions = EnvOptions.from_keywords(
            options,
            scenario=scenario,
            config=config,
            trajectory=trajectory,
            dt=dt,
            substeps=substeps,
            horizon=horizon,
            reward_weights=reward_weights,
            observation_scales=observation_scales,
            overrides=overrides,
            action_mode=action_mode,
            residual_controller=residual_controller,
            residual_scale=residual_scale,
            action_clip=action_clip,
        )
        #: The resolved native configuration (``options.env_config``).
        self.config: _native.EnvConfig = self.options.env_config
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"unknown render_mode {render_mode!r}; valid: {', '.join(self.metadata['render_modes'])}"
            )
        self.render_mode = render_mode
        from spherical_gym.render import check_render_size

        self._render_size = check_render_size(render_width, render_height, render_window, prefix="render_")
        self.observation_space = observation_space(self.config)
        self.action_space = action_space()
        self.torque_limit_nm = np.asarray(self.config.torque_limit_nm, dtype=np.float64)
        self._native = self.options.native_env()
        self._needs_reset = True
        self._native_seeded = False
        self._renderer: Any = None

    @property
    def action_options(self) -> ActionOptions:
        """How actions are read (``options.action``: mode, controller, scale, clipping)."""
        return self.options.action

    @property
    def native(self) -> _native.Env:
        """The underlying Rust environment."""
        return self._native

    @property
    def dt(self) -> float:
        """Control period, s."""
        return self.config.dt_s

    @property
    def horizon(self) -> int:
        """Episode length in control steps."""
        return self.config.horizon_steps

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Starts a new episode (see the class docstring, Seeding); returns ``(obs, info)``.

        ``options`` is accepted for API compatibility; no option is defined (unknown keys raise
        ``ValueError``).
        """
        if options:
            raise ValueError(f"unknown reset options {sorted(options)}; no reset option is defined")
        super().reset(seed=seed)
        if seed is not None:
            obs = self._native.reset(native_seed(seed))
        elif not self._native_seeded:
            obs = self._native.reset(int(self.np_random.integers(0, 2**63)))
        else:
            obs = self._native.reset(None)
        self._native_seeded = True
        self._needs_reset = False
        if self._renderer is not None:
            self._renderer.clear()
        info = {"true_params": parse_true_params(self._native.true_params_json())}
        if self.render_mode == "human":
            self.render()
        return obs, info

    def step(self, action: np.ndarray) -> tuple[np.ndarray, SupportsFloat, bool, bool, dict[str, Any]]:
        """Applies ``action`` for one control period; returns ``(obs, reward, terminated, truncated, info)``.

        Raises:
            ValueError: wrong shape, NaN/inf, or out of [-1, 1] without ``action_clip``.
            TypeError: a non-numeric action, or a numpy masked array (refused by the native
                reader: its mask would be ignored).
            gymnasium.error.ResetNeeded: before the first ``reset()``.
            spherical_gym.EpisodeOverError: after the episode ended, until ``reset()``.
        """
        if self._needs_reset:
            raise ResetNeeded("call reset() before step()")
        obs, reward, terminated, truncated, terms, termination = self._native.step(action)
        info: dict[str, Any] = {"reward_terms": terms}
        if terminated:
            info["termination"] = termination
        if terminated or truncated:
            info["episode_metrics"] = self._native.episode_metrics()
        if self.render_mode is not None:
            self._record()
            if self.render_mode == "human":
                self.render()
        return obs, float(reward), bool(terminated), bool(truncated), info

    def decode_observation(self, obs: np.ndarray) -> dict[str, np.ndarray]:
        """Physical values of observation(s) ``obs`` ((26,) or (N, 26)): a dict of float64 arrays
        ``e``, ``ed``, ``q``, ``qd``, ``q_ref``, ``qd_ref``, ``qdd_ref``, ``prev_action`` (rad, rad/s,
        rad/s²; γ recovered by atan2)."""
        return self.config.decode_observation(obs)

    def true_state(self) -> dict[str, Any]:
        """The true (unobserved) state now: ``t`` (s), ``q``, ``qd``, ``q_ref``, ``qd_ref`` (rad,
        rad/s) and ``tau``, the torque applied in the last step (N·m)."""
        q, qd = self._native.state()
        q_ref, qd_ref, _ = self._native.reference()
        return {
            "t": self._native.time_s,
            "q": q,
            "qd": qd,
            "q_ref": q_ref,
            "qd_ref": qd_ref,
            "tau": self._native.applied_torque(),
        }

    def true_params(self) -> dict[str, Any]:
        """The sampled true parameters of the current episode (as in the reset info)."""
        return parse_true_params(self._native.true_params_json())

    def episode_metrics(self) -> dict[str, Any]:
        """The metrics of the running episode so far (of the finished one once it ended)."""
        return self._native.episode_metrics() if self._native.is_done else self._native.running_metrics()

    # ----------------------------------------------------------------- rendering
    def _ensure_renderer(self) -> Any:
        if self._renderer is None:
            from spherical_gym.render import Renderer

            width, height, window = self._render_size
            self._renderer = Renderer(self.render_mode or "rgb_array", width, height, window)
        return self._renderer

    def _record(self) -> None:
        state = self.true_state()
        err = np.angle(np.exp(1j * (state["q"] - state["q_ref"])))
        self._ensure_renderer().record(state["t"], err, state["tau"])

    def render(self) -> np.ndarray | None:
        """The current frame: an (H, W, 3) uint8 array (``rgb_array``), or None (``human``, drawn
        in a window; or no render mode)."""
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode='rgb_array' or 'human'")
            return None
        state = self.true_state()
        return self._ensure_renderer().draw(state["t"], state["q"], state["q_ref"], self.torque_limit_nm)

    def close(self) -> None:
        """Releases the renderer (closing twice is allowed)."""
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    # ----------------------------------------------------------------- copying
    def _init_kwargs(self) -> dict[str, Any]:
        """The constructor keywords that rebuild this environment (options and render settings)."""
        width, height, window = self._render_size
        return {
            "options": self.options,
            "render_mode": self.render_mode,
            "render_width": width,
            "render_height": height,
            "render_window": window,
        }

    def __getstate__(self) -> dict[str, Any]:
        rng = self._np_random.bit_generator.state if self._np_random is not None else None
        return {"kwargs": self._init_kwargs(), "np_random_state": rng, "spec": self.spec}

    def __setstate__(self, state: dict[str, Any]) -> None:
        # Also reads the states of earlier versions, whose kwargs held the option keywords.
        self.__init__(**state["kwargs"])  # type: ignore[misc]
        self.spec = state.get("spec")
        if state.get("np_random_state") is not None:
            self._np_random = np.random.Generator(np.random.PCG64())
            self._np_random.bit_generator.state = state["np_random_state"]

    def __deepcopy__(self, memo: dict[int, Any]) -> SphericalActuatorEnv:
        new = type(self).__new__(type(self))
        memo[id(self)] = new
        for key, value in self.__dict__.items():
            if key == "_native":
                new.__dict__[key] = value.clone()
            elif key == "_renderer":
                new.__dict__[key] = None
            elif key in ("config", "options"):
                new.__dict__[key] = value  # immutable
            else:
                new.__dict__[key] = copy.deepcopy(value, memo)
        return new
