"""Gymnasium environment ``flexjoint/FlexibleJoint-v0``: the flexible-joint plant as an MDP.

The environment contains no formula of the plant: it advances the state with the
compiled per-step API :func:`flexjoint.kernel.integrate` (the very integrator of the
batch simulator), reads the reference with :func:`flexjoint.references.reference_value`
and the deterministic disturbances with the kernel's own function. Driven by the same
torques it reproduces :func:`flexjoint.simulate.simulate` state for state, and its
episode return is ``-J``, the negated cost of docs/method.md §2 (see ``docs/env.md``).

Importing :mod:`flexjoint` calls :func:`register_envs`; so does Gymnasium's
``"flexjoint:flexjoint/FlexibleJoint-v0"`` module-prefixed id.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from numpy.typing import ArrayLike, NDArray

from ._validate import positive
from .disturbances import Disturbance
from .errors import ConfigError, ParameterError
from .kernel import INTEGRATORS, _deterministic_disturbance, integrate
from .plant import PlantParams
from .references import Reference, reference_value
from .simulate import SimConfig

__all__ = [
    "DEFAULT_DIVERGENCE_PENALTY",
    "DEFAULT_U_MAX",
    "ENV_ID",
    "MAX_EPISODE_STEPS",
    "OBS_FIELDS",
    "FlexibleJointEnv",
    "register_envs",
]

#: Registered id of the environment.
ENV_ID = "flexjoint/FlexibleJoint-v0"
#: Control steps per episode (10 s at Tc = 0.05 s), applied by Gymnasium's TimeLimit.
MAX_EPISODE_STEPS: int = SimConfig().n_control
#: Default torque scale ``u_max`` (N·m): above every paper controller's peak torque
#: (< 150 N·m) and a power of two, so that ``u_max * (u / u_max) == u`` exactly.
DEFAULT_U_MAX = 256.0
#: Default extra penalty (rad) subtracted from the reward of the step that diverges.
DEFAULT_DIVERGENCE_PENALTY = 1.0e4
#: Names of the observation entries, in order.
OBS_FIELDS: tuple[str, ...] = ("x1", "x2", "x3", "x4", "x1d", "x1d_dot")

def _as_plant(value: object) -> PlantParams:
    if value is None:
        return PlantParams()
    if isinstance(value, PlantParams):
        return value
    if isinstance(value, Mapping):
        return PlantParams.from_mapping(value)
    raise ConfigError(f"plant must be PlantParams or a mapping, got {type(value).__name__}")


def _as_state(value: ArrayLike, limit: float, what: str) -> NDArray[np.float64]:
    try:
        arr = np.array(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise ParameterError(f"{what} must be 4 numbers [x1, x2, x3, x4], got {value!r}") from None
    if arr.shape != (4,):
        raise ParameterError(f"{what} must have shape (4,), got {arr.shape}")
    if not np.all(np.isfinite(arr)) or np.any(np.abs(arr) > limit):
        raise ParameterError(f"{what} must be finite with |x_i| <= {limit:g}, got {arr.tolist()}")
    return arr


def _reference_bound(ref: Reference) -> float:
    """Largest ``|x1d|`` or ``|x1d'|`` the reference takes (for the observation bounds)."""
    bound = abs(ref.amplitude)
    if ref.kind == "sine":
        bound = max(bound, abs(ref.amplitude * ref.omega))
    elif ref.kind == "square":
        bound = max(bound, abs(ref.low))
    return bound


class FlexibleJointEnv(gym.Env[NDArray[np.float64], NDArray[np.float64]]):
    r"""Torque control of the single-link flexible-joint manipulator (docs/method.md §1–§3).

    ## Description

    A motor drives a link through a torsional spring; the agent chooses the motor
    torque every control period ``Tc = 0.05 s`` and the link angle ``x1`` should follow
    a reference ``x1d(t)``. The torque is held for the 10 forward-Euler steps of
    ``dt = 0.005 s`` that make up one control period (zero-order hold), exactly as in
    the paper's simulation and in :func:`flexjoint.simulate.simulate`. Episodes last
    200 control steps (10 s) when made with :func:`gymnasium.make`.

    ## Action space

    ``Box(-1.0, 1.0, shape=(1,), dtype=float64)``: the normalized torque ``a``.

    | index | action | min | max |
    |---|---|---|---|
    | 0 | normalized motor torque ``a``; torque ``u = u_max · clip(a, -1, 1)`` N·m | -1 | 1 |

    Actions outside ``[-1, 1]`` are clipped. A NaN action makes the state non-finite,
    i.e. the episode diverges (below).

    ## Observation space

    ``Box(-L, L, shape=(6,), dtype=float64)``, ``L`` = 1e6 (the divergence limit).

    | index | observation | symbol | unit |
    |---|---|---|---|
    | 0 | link angle | x1 | rad |
    | 1 | link angular velocity | x2 | rad/s |
    | 2 | motor angle | x3 | rad |
    | 3 | motor angular velocity | x4 | rad/s |
    | 4 | link-angle reference at the same time | x1d | rad |
    | 5 | reference derivative | x1d_dot | rad/s |

    Angles are not wrapped; ``x1 = 0`` is the horizontal link, gravity pulls towards
    ``x1 = -π/2``. The state never leaves ``[-L, L]`` (a step that would is the
    divergence below), so every observation lies in the space.

    ## Reward

    | step | reward (rad) |
    |---|---|
    | step ``n``, applied to the observation at ``t_n = n Tc`` | ``-abs(x1d(t_n) - x1(t_n))`` |
    | the step whose integration diverges | the same, minus ``divergence_penalty`` |

    The reward of a step is the tracking error **of the observation the action is
    applied to**, so over the 200 steps of an episode the return is exactly
    ``-J = -Σ_{n=0}^{199} |e1(t_n)|``, the negated cost of docs/method.md §2 (``t = 0``
    included), i.e. ``-simulate(...).cost`` for the same torques.

    ## Starting state

    ``x(0) = x0`` (zero by default; the paper's), deterministic; ``reset(options={"x0":
    [...]})`` overrides it for one episode. The first observation is
    ``[x0, x1d(0), x1d_dot(0)]``.

    ## Episode end

    | condition | signal |
    |---|---|
    | some ``x_i`` becomes non-finite or exceeds ``L`` = 1e6 in magnitude | ``terminated=True`` |
    | 200 control steps (``max_episode_steps`` of the registration) | ``truncated=True`` |

    On termination the observation holds the last valid state. Truncation comes from
    Gymnasium's ``TimeLimit``; the raw class (not made with :func:`gymnasium.make`) has
    no time limit.

    ``info`` (from ``reset`` and ``step``) is ``{"t": t, "e1": e1, "diverged": bool}``:
    the time (s) of the returned observation and its error ``x1d - x1`` (rad) — minus
    its absolute value is the next step's reward.

    ## Seeding

    All randomness comes from Gymnasium's ``np_random`` (seeded by ``reset(seed=...)``;
    a later ``reset()`` without a seed continues its stream). The ``uniform``
    disturbance draws ``np_random.uniform(-A, A)`` for ``(d1, d2)`` at every Euler step
    (a ``(10, 2)`` block per control step), or once per control step with
    ``redraw="control"``; deterministic disturbances (``step``, ``sine``, ``pulse``)
    are evaluated at the Euler times ``j dt``. Gymnasium seeds ``np_random`` exactly as
    ``numpy.random.default_rng(s)``, the kernel's stream for seed ``s``, and the draws are
    made in the kernel's order: ``reset(seed=s)`` reproduces the disturbance of
    ``simulate(..., seed=s)`` bit for bit.

    ## Arguments

    | keyword | accepts | default |
    |---|---|---|
    | ``reference`` | ``"step"``, ``"sine"``, ``"square"``, ``Reference`` or mapping | ``"step"`` |
    | ``disturbance`` | ``"none"``, ``"uniform"``, ... , ``Disturbance`` or mapping | ``"none"`` |
    | ``plant`` | ``PlantParams`` or mapping of its fields | the paper's values |
    | ``x0`` | initial state, 4 floats (rad, rad/s, rad, rad/s) | ``[0, 0, 0, 0]`` |
    | ``integrator`` | ``"euler"`` (the paper's), ``"rk4"`` or ``"exact"`` (ZOH), per ``dt`` step | ``"euler"`` |
    | ``u_max`` | torque (N·m) of the action ``a = 1``, > 0 | 256.0 |
    | ``divergence_penalty`` | extra cost (rad) of the diverging step, >= 0 | 1e4 |
    | ``render_mode`` | ``None`` or ``"rgb_array"`` (400×400 frame, matplotlib) | ``None`` |

    ``reference`` and ``disturbance`` follow docs/method.md §3 and §2
    (:class:`~flexjoint.references.Reference`, :class:`~flexjoint.disturbances.Disturbance`;
    ``"uniform"`` is the paper's ±10 rad/s² redrawn every Euler step). Invalid arguments raise
    :class:`~flexjoint.errors.ConfigError` (names, types, keys) or
    :class:`~flexjoint.errors.ParameterError` (values).

    ## Version history

    * v0: initial version.

    Examples
    --------
    >>> import gymnasium as gym
    >>> import flexjoint
    >>> env = gym.make("flexjoint/FlexibleJoint-v0", reference="sine", disturbance="uniform")
    >>> obs, info = env.reset(seed=0)
    >>> obs.shape, info["t"]
    ((6,), 0.0)
    >>> obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
    >>> round(info["t"], 3), terminated
    (0.05, False)
    """

    metadata: dict[str, Any] = {  # noqa: RUF012 - Gymnasium's convention
        "render_modes": ["rgb_array"],
        "render_fps": 20,
    }

    def __init__(
        self,
        reference: str | Reference | Mapping[str, Any] = "step",
        disturbance: str | Disturbance | Mapping[str, Any] = "none",
        plant: PlantParams | Mapping[str, Any] | None = None,
        x0: ArrayLike | None = None,
        integrator: str = "euler",
        u_max: float = DEFAULT_U_MAX,
        divergence_penalty: float = DEFAULT_DIVERGENCE_PENALTY,
        render_mode: str | None = None,
    ) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ConfigError(
                f"unknown render_mode {render_mode!r}; choose None or "
                f"{', '.join(map(repr, self.metadata['render_modes']))}"
            )
        if not isinstance(integrator, str):
            raise ConfigError(f"integrator must be a name, got {type(integrator).__name__}")
        config = SimConfig(integrator=integrator)
        self.reference = Reference.from_name(reference)
        self.disturbance = Disturbance.from_name(disturbance)
        self.plant = _as_plant(plant)
        self.config = config
        self.u_max = positive("u_max", u_max)
        self.divergence_penalty = positive(
            "divergence_penalty", divergence_penalty, allow_zero=True
        )
        self.render_mode = render_mode

        limit = float(config.divergence_limit)
        bound = _reference_bound(self.reference)
        if bound > limit:
            raise ParameterError(
                f"reference magnitude {bound:g} exceeds the observation bound {limit:g}"
            )
        self._x0 = np.zeros(4) if x0 is None else _as_state(x0, limit, "x0")

        self._limit = limit
        self._dt = float(config.dt)
        self._spc = int(config.steps_per_control)
        self._tc = self._spc * self._dt  # t_n = n * Tc, computed as in the kernel
        self._integrator = INTEGRATORS.index(config.integrator)
        self._p = self.plant.to_array()
        self._ref = self.reference.to_array()
        self._dist = self.disturbance.to_array()
        a1, a2 = self.disturbance.amplitudes
        self._d_low = np.array([-a1, -a2], dtype=np.float64)
        self._d_high = np.array([a1, a2], dtype=np.float64)
        self._d_zero = np.zeros((self._spc, 2), dtype=np.float64)

        self.action_space = spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float64)
        self.observation_space = spaces.Box(-limit, limit, shape=(6,), dtype=np.float64)

        self._x = self._x0.copy()
        self._n = 0
        self._e1 = 0.0
        self._u = 0.0
        self._diverged = False
        self._fig: Any = None
        self._render_parts: dict[str, Any] = {}

    # ------------------------------------------------------------------ state
    @property
    def state(self) -> NDArray[np.float64]:
        """A copy of the current state ``[x1, x2, x3, x4]`` (rad, rad/s, rad, rad/s)."""
        return self._x.copy()

    @property
    def t(self) -> float:
        """Time of the current observation, s (``n Tc``)."""
        return self._n * self._tc

    @property
    def control_period(self) -> float:
        """Control period ``Tc``, s (one :meth:`step`)."""
        return self._tc

    def _observe(self) -> NDArray[np.float64]:
        x1d, x1d_dot = reference_value(self._n * self._tc, self._ref)
        self._e1 = float(x1d - self._x[0])
        x = self._x
        return np.array([x[0], x[1], x[2], x[3], x1d, x1d_dot], dtype=np.float64)

    def _info(self) -> dict[str, Any]:
        return {"t": self._n * self._tc, "e1": self._e1, "diverged": self._diverged}

    def _disturbance_block(self, n: int) -> NDArray[np.float64]:
        """``(d1, d2)`` for the Euler steps of control step ``n``, shape ``(steps, 2)``."""
        kind = self.disturbance.kind
        if kind == "none":
            return self._d_zero
        if kind == "uniform":
            if self.disturbance.redraw == "control":
                pair = self.np_random.uniform(low=self._d_low, high=self._d_high)
                return np.ascontiguousarray(np.broadcast_to(pair, (self._spc, 2)))
            return self.np_random.uniform(
                low=self._d_low, high=self._d_high, size=(self._spc, 2)
            )
        d = np.empty((self._spc, 2), dtype=np.float64)
        j0 = n * self._spc
        for i in range(self._spc):
            d[i, 0], d[i, 1] = _deterministic_disturbance((j0 + i) * self._dt, self._dist)
        return d

    # ------------------------------------------------------------------ API
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[NDArray[np.float64], dict[str, Any]]:
        """Start an episode at ``x0`` (or ``options["x0"]``); see the class docstring.

        Parameters
        ----------
        seed : int, optional
            Seeds ``np_random`` (Gymnasium's seeding); ``None`` continues the stream.
        options : dict, optional
            ``{"x0": [x1, x2, x3, x4]}`` overrides the initial state of this episode.

        Returns
        -------
        observation : ndarray, shape (6,)
            ``[x1, x2, x3, x4, x1d, x1d_dot]`` at ``t = 0``.
        info : dict
            ``{"t": 0.0, "e1": x1d(0) - x1(0), "diverged": False}``.
        """
        x0 = self._x0
        if options:
            unknown = sorted(set(options) - {"x0"})
            if unknown:
                raise ConfigError(
                    f"unknown reset option(s) {', '.join(map(repr, unknown))}; allowed: 'x0'"
                )
            x0 = _as_state(options["x0"], self._limit, "options['x0']")
        super().reset(seed=seed)
        self._x = x0.copy()
        self._n = 0
        self._u = 0.0
        self._diverged = False
        return self._observe(), self._info()

    def step(
        self, action: NDArray[np.float64]
    ) -> tuple[NDArray[np.float64], float, bool, bool, dict[str, Any]]:
        """Apply ``u = u_max · clip(a, -1, 1)`` for one control period ``Tc``.

        Parameters
        ----------
        action : array_like, shape (1,)
            Normalized torque ``a``.

        Returns
        -------
        observation : ndarray, shape (6,)
            At ``t_{n+1}``.
        reward : float
            ``-|e1(t_n)|`` of the observation the action was applied to (minus the
            divergence penalty on the diverging step).
        terminated : bool
            The state diverged during this step.
        truncated : bool
            Always False here (the registration's ``TimeLimit`` truncates).
        info : dict
            ``{"t", "e1", "diverged"}`` of the returned observation.
        """
        a = np.asarray(action, dtype=np.float64)
        if a.size != 1:
            raise ParameterError(
                f"action must hold one value (the normalized torque), got shape {a.shape}"
            )
        u = self.u_max * float(np.clip(a.reshape(-1)[0], -1.0, 1.0))
        reward = -abs(self._e1)
        d = self._disturbance_block(self._n)
        diverged = bool(
            integrate(self._x, u, d, self._p, self._dt, self._integrator, self._limit)
        )
        self._n += 1
        self._u = u
        self._diverged = diverged
        if diverged:
            reward -= self.divergence_penalty
        obs = self._observe()
        return obs, float(reward), diverged, False, self._info()

    # ------------------------------------------------------------------ rendering
    def render(self) -> NDArray[np.uint8] | None:
        """Return an RGB frame (``render_mode="rgb_array"``): link, motor and reference.

        The link (blue) is drawn at ``x1``, the reference (dashed grey) at ``x1d``, the
        motor pointer (red) at ``x3``; the spring deflection is their difference.
        """
        if self.render_mode is None:
            gym.logger.warn(
                "You are calling render method without specifying any render mode. "
                'Create the environment with render_mode="rgb_array".'
            )
            return None
        return self._render_rgb()

    def _render_rgb(self) -> NDArray[np.uint8]:
        if self._fig is None:
            from matplotlib.backends.backend_agg import FigureCanvasAgg
            from matplotlib.figure import Figure
            from matplotlib.patches import Circle

            fig = Figure(figsize=(4, 4), dpi=100)
            FigureCanvasAgg(fig)
            ax = fig.add_axes((0.0, 0.0, 1.0, 1.0))
            ax.set_xlim(-1.3, 1.3)
            ax.set_ylim(-1.3, 1.3)
            ax.set_aspect("equal")
            ax.axis("off")
            ax.add_patch(Circle((0.0, 0.0), 0.3, fill=False, color="tab:red", lw=2))
            (ref_line,) = ax.plot([], [], "--", color="0.4", lw=2, zorder=5)
            (link_line,) = ax.plot([], [], "-", color="tab:blue", lw=6, solid_capstyle="round")
            (motor_line,) = ax.plot([], [], "-", color="tab:red", lw=3)
            text = ax.text(-1.25, 1.15, "", fontsize=9, family="monospace")
            self._fig = fig
            self._render_parts = {
                "ref": ref_line, "link": link_line, "motor": motor_line, "text": text,
            }
        parts = self._render_parts
        x1, x3 = float(self._x[0]), float(self._x[2])
        x1d, _ = reference_value(self._n * self._tc, self._ref)
        parts["ref"].set_data([0.0, math.cos(x1d)], [0.0, math.sin(x1d)])
        parts["link"].set_data([0.0, math.cos(x1)], [0.0, math.sin(x1)])
        parts["motor"].set_data([0.0, 0.3 * math.cos(x3)], [0.0, 0.3 * math.sin(x3)])
        parts["text"].set_text(f"t = {self._n * self._tc:6.2f} s   u = {self._u:8.2f} N·m")
        canvas = self._fig.canvas
        canvas.draw()
        frame: NDArray[np.uint8] = np.asarray(canvas.buffer_rgba())[..., :3].copy()
        return frame

    def close(self) -> None:
        """Release the rendering figure (safe to call twice)."""
        self._fig = None
        self._render_parts = {}


def register_envs() -> None:
    """Register ``flexjoint/FlexibleJoint-v0`` with Gymnasium (idempotent).

    Called on ``import flexjoint`` and by the ``gymnasium.envs`` entry point.
    """
    if ENV_ID in gym.registry:
        return
    gym.register(
        id=ENV_ID,
        entry_point="flexjoint.env:FlexibleJointEnv",
        max_episode_steps=MAX_EPISODE_STEPS,
    )
