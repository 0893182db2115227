"""Matplotlib rendering of the spherical actuator: a 3D view of the rotor plus error and torque traces.

The renderer draws with the Agg canvas (headless, no display needed). ``rgb_array`` returns the
frame as an (H, W, 3) uint8 array; ``human`` shows it in a pyplot window when an interactive
backend is available (otherwise the frame is drawn off-screen and nothing is shown).

The 3D view shows the rotor sphere, its shaft (body z axis, R(q)·e_z with R = Rx(α)·Ry(β)·Rz(γ)),
a short spoke along the body x axis (so the spin γ is visible) and the reference shaft direction
R(q_d)·e_z, dashed.
"""

from __future__ import annotations

import numbers
from collections import deque
from typing import Any

import numpy as np

__all__ = ["RENDER_SIZE_RANGE", "RENDER_WINDOW_RANGE", "Renderer", "check_render_size", "rotation_matrix"]

AXES = ("α", "β", "γ")
COLORS = ("tab:blue", "tab:orange", "tab:green")


def rotation_matrix(q: np.ndarray) -> np.ndarray:
    """R = Rx(α)·Ry(β)·Rz(γ) of intrinsic XYZ Euler angles q = (α, β, γ)."""
    a, b, g = (float(v) for v in q)
    ca, sa, cb, sb, cg, sg = np.cos(a), np.sin(a), np.cos(b), np.sin(b), np.cos(g), np.sin(g)
    rx = np.array([[1, 0, 0], [0, ca, -sa], [0, sa, ca]])
    ry = np.array([[cb, 0, sb], [0, 1, 0], [-sb, 0, cb]])
    rz = np.array([[cg, -sg, 0], [sg, cg, 0], [0, 0, 1]])
    return rx @ ry @ rz


#: Allowed frame sizes (pixels) and trace windows (control steps) of the renderers.
RENDER_SIZE_RANGE = (16, 8192)
RENDER_WINDOW_RANGE = (1, 10_000_000)


def check_render_size(width: Any, height: Any, window: Any, prefix: str = "") -> tuple[int, int, int]:
    """``(width, height, window)`` checked to be integers in their ranges (not truncated floats).

    Args:
        width, height: the frame size in pixels, each in :data:`RENDER_SIZE_RANGE`.
        window: the control steps shown in the traces, in :data:`RENDER_WINDOW_RANGE`.
        prefix: put before the argument names in messages (``"render_"`` for the environments).

    Raises:
        TypeError: a value that is not an int (a float, a bool or a string).
        ValueError: a value out of its range; the message names the argument and the range.
    """
    out = []
    for name, value, (low, high) in (
        ("width", width, RENDER_SIZE_RANGE),
        ("height", height, RENDER_SIZE_RANGE),
        ("window", window, RENDER_WINDOW_RANGE),
    ):
        if isinstance(value, bool) or not isinstance(value, numbers.Integral):
            raise TypeError(f"`{prefix}{name}` must be an int, got {type(value).__name__} ({value!r})")
        if not low <= int(value) <= high:
            raise ValueError(
                f"invalid `{prefix}{name}` = {int(value)}: allowed an integer in [{low}, {high}]"
            )
        out.append(int(value))
    return out[0], out[1], out[2]


class Renderer:
    """Draws frames of one environment; keeps the last ``window`` steps of error and torque.

    Args:
        mode: ``"rgb_array"`` or ``"human"``.
        width, height: frame size in pixels.
        window: number of recent control steps shown in the traces.
    """

    def __init__(self, mode: str, width: int = 720, height: int = 480, window: int = 1000) -> None:
        if mode not in ("rgb_array", "human"):
            raise ValueError(f"unknown render mode {mode!r}; valid: rgb_array, human")
        width, height, window = check_render_size(width, height, window)
        self.mode = mode
        self.width, self.height = width, height
        self.t: deque[float] = deque(maxlen=window)
        self.err_deg: deque[np.ndarray] = deque(maxlen=window)
        self.tau: deque[np.ndarray] = deque(maxlen=window)
        self._fig: Any = None
        self._artists: dict[str, Any] = {}

    def clear(self) -> None:
        """Forgets the traces (at reset)."""
        self.t.clear()
        self.err_deg.clear()
        self.tau.clear()

    def record(self, t: float, err_rad: np.ndarray, tau_nm: np.ndarray) -> None:
        """Appends one control step: time (s), true tracking error (rad), applied torque (N·m)."""
        self.t.append(float(t))
        self.err_deg.append(np.degrees(np.asarray(err_rad, dtype=np.float64)))
        self.tau.append(np.asarray(tau_nm, dtype=np.float64).copy())

    def _build(self, torque_limit: np.ndarray) -> None:
        from matplotlib.figure import Figure

        dpi = 100
        if self.mode == "human":
            import matplotlib.pyplot as plt

            fig = plt.figure(figsize=(self.width / dpi, self.height / dpi), dpi=dpi)
        else:
            from matplotlib.backends.backend_agg import FigureCanvasAgg

            fig = Figure(figsize=(self.width / dpi, self.height / dpi), dpi=dpi)
            FigureCanvasAgg(fig)
        grid = fig.add_gridspec(2, 2, width_ratios=(1.0, 1.2), left=0.02, right=0.97, top=0.93, bottom=0.1)
        ax3d = fig.add_subplot(grid[:, 0], projection="3d")
        u, v = np.mgrid[0 : 2 * np.pi : 16j, 0 : np.pi : 9j]
        r = 0.5
        ax3d.plot_wireframe(
            r * np.cos(u) * np.sin(v), r * np.sin(u) * np.sin(v), r * np.cos(v), color="0.75", linewidth=0.5
        )
        (shaft,) = ax3d.plot([0, 0], [0, 0], [0, 1], color="tab:red", linewidth=3, label="shaft")
        (spoke,) = ax3d.plot([0, 0], [0, 0], [0, 0], color="tab:purple", linewidth=2)
        (ref,) = ax3d.plot(
            [0, 0], [0, 0], [0, 1], color="k", linestyle="--", linewidth=1.5, label="reference"
        )
        for setter in (ax3d.set_xlim, ax3d.set_ylim, ax3d.set_zlim):
            setter(-1, 1)
        ax3d.set_box_aspect((1, 1, 1))
        ax3d.set_xticks([])
        ax3d.set_yticks([])
        ax3d.set_zticks([])
        ax3d.legend(loc="upper left", fontsize=7)
        title = ax3d.set_title("t = 0.000 s", fontsize=9)

        ax_err = fig.add_subplot(grid[0, 1])
        ax_tau = fig.add_subplot(grid[1, 1], sharex=ax_err)
        err_lines = [
            ax_err.plot([], [], color=c, label=f"e_{n}")[0] for n, c in zip(AXES, COLORS, strict=True)
        ]
        tau_lines = [
            ax_tau.plot([], [], color=c, label=f"τ_{n}")[0] for n, c in zip(AXES, COLORS, strict=True)
        ]
        ax_err.set_ylabel("error (°)", fontsize=8)
        ax_tau.set_ylabel("torque (N·m)", fontsize=8)
        ax_tau.set_xlabel("t (s)", fontsize=8)
        limit = float(np.max(torque_limit))
        ax_tau.set_ylim(-1.05 * limit, 1.05 * limit)
        for ax in (ax_err, ax_tau):
            ax.tick_params(labelsize=7)
            ax.grid(alpha=0.3)
            ax.legend(loc="upper right", fontsize=7, ncol=3)
        self._fig = fig
        self._artists = {
            "shaft": shaft,
            "spoke": spoke,
            "ref": ref,
            "title": title,
            "ax_err": ax_err,
            "err": err_lines,
            "tau": tau_lines,
        }

    def draw(self, t: float, q: np.ndarray, q_ref: np.ndarray, torque_limit: np.ndarray) -> np.ndarray | None:
        """Draws the frame for true angles ``q`` and reference ``q_ref`` (rad).

        Returns:
            The (H, W, 3) uint8 frame in ``rgb_array`` mode, None in ``human`` mode.
        """
        if self._fig is None:
            self._build(torque_limit)
        a = self._artists
        rot, rot_ref = rotation_matrix(q), rotation_matrix(q_ref)
        z, x, z_ref = rot[:, 2], rot[:, 0], rot_ref[:, 2]
        a["shaft"].set_data_3d([0, z[0]], [0, z[1]], [0, z[2]])
        tip = 0.5 * z
        a["spoke"].set_data_3d(
            [tip[0], tip[0] + 0.3 * x[0]], [tip[1], tip[1] + 0.3 * x[1]], [tip[2], tip[2] + 0.3 * x[2]]
        )
        a["ref"].set_data_3d([0, z_ref[0]], [0, z_ref[1]], [0, z_ref[2]])
        a["title"].set_text(f"t = {t:.3f} s")
        if self.t:
            ts = np.fromiter(self.t, dtype=np.float64)
            err = np.asarray(self.err_deg)
            tau = np.asarray(self.tau)
            for i in range(3):
                a["err"][i].set_data(ts, err[:, i])
                a["tau"][i].set_data(ts, tau[:, i])
            span = max(float(ts[-1] - ts[0]), 1e-3)
            a["ax_err"].set_xlim(ts[0], ts[0] + span)
            peak = float(np.max(np.abs(err))) if err.size else 1.0
            a["ax_err"].set_ylim(-1.1 * max(peak, 1e-3), 1.1 * max(peak, 1e-3))
        if self.mode == "human":
            import matplotlib.pyplot as plt

            self._fig.canvas.draw_idle()
            if plt.get_backend().lower() != "agg":
                plt.pause(1e-3)
            return None
        self._fig.canvas.draw()
        frame = np.asarray(self._fig.canvas.buffer_rgba())[..., :3]
        return np.ascontiguousarray(frame, dtype=np.uint8)

    def close(self) -> None:
        """Releases the figure."""
        if self._fig is not None and self.mode == "human":
            import matplotlib.pyplot as plt

            plt.close(self._fig)
        self._fig = None
        self._artists = {}


class BatchRenderer:
    """Renderers for the first ``count`` environments of a native batch (vector environments).

    Args:
        batch: the native ``BatchEnv``.
        count: number of environments drawn (the first ones).
        width, height, window: as for :class:`Renderer`.
    """

    def __init__(
        self, batch: Any, count: int, width: int = 720, height: int = 480, window: int = 1000
    ) -> None:
        self.batch = batch
        self.count = max(1, min(int(count), batch.num_envs))
        self.renderers = [Renderer("rgb_array", width, height, window) for _ in range(self.count)]
        self.torque_limit = np.asarray(batch.config.torque_limit_nm, dtype=np.float64)

    def clear(self, mask: np.ndarray | None = None) -> None:
        """Forgets the traces of the environments in ``mask`` (all when None)."""
        for i, r in enumerate(self.renderers):
            if mask is None or bool(mask[i]):
                r.clear()

    def record(self) -> None:
        """Appends the current step of every drawn environment."""
        q, _ = self.batch.states()
        q_ref = self.batch.references()[0]
        tau = self.batch.applied_torques()
        t = self.batch.step_indices().astype(np.float64) * self.batch.config.dt_s
        err = np.angle(np.exp(1j * (q - q_ref)))
        for i, r in enumerate(self.renderers):
            r.record(t[i], err[i], tau[i])

    def frames(self) -> tuple[np.ndarray, ...]:
        """One (H, W, 3) uint8 frame per drawn environment."""
        q, _ = self.batch.states()
        q_ref = self.batch.references()[0]
        t = self.batch.step_indices().astype(np.float64) * self.batch.config.dt_s
        out = []
        for i, r in enumerate(self.renderers):
            frame = r.draw(t[i], q[i], q_ref[i], self.torque_limit)
            assert frame is not None
            out.append(frame)
        return tuple(out)

    def close(self) -> None:
        """Releases every figure."""
        for r in self.renderers:
            r.close()
