"""Gymnasium environment ``flexjoint/FlexibleJointArm-v0``: the n-link flexible-joint arm as an MDP.

The environment holds no formula of the arm: it advances the state with the kernel's own
integration step for the arm (:func:`flexjoint.arm.kernel.arm_integrate_for`), reads the
references with the kernel's reference function and the deterministic disturbances with
the kernel's own function. Driven by the same torques it reproduces
:func:`flexjoint.simulate.simulate` (with an :class:`~flexjoint.arm.ArmParams` plant) state for
state, and its episode return is ``-J``, the negated cost ``Σ_n Σ_joints |e1_i(t_n)|``
(``docs/arm.md``, "Gymnasium environment").

Importing :mod:`flexjoint` registers it (:func:`register_arm_env`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from numpy.typing import ArrayLike, NDArray

from .._validate import positive
from ..disturbances import Disturbance
from ..errors import ConfigError, ParameterError
from ..kernel import INTEGRATORS, deterministic_disturbance
from ..references import Reference, reference_derivatives
from ..simulate import MAX_SEED, SimConfig
from .kernel import arm_integrate_for, arm_step_work_size
from .params import ArmParams, load_arm

__all__ = [
    "ARM_ENV_ID",
    "ARM_RESET_OPTIONS",
    "DEFAULT_ARM_U_MAX",
    "FlexibleJointArmEnv",
    "arm_obs_fields",
    "register_arm_env",
]

#: Registered id of the environment.
ARM_ENV_ID = "flexjoint/FlexibleJointArm-v0"
#: Default torque scale ``u_max`` (N·m) of every joint: the smallest power of two above the
#: largest torque any gain set of the two-link pd-pd tuning box
#: (:func:`flexjoint.arm.tuning.arm_default_space`, ``kp1, kp2 ≤ 150``) applies at the default
#: step from rest, 1676 N·m on joint 1 (``docs/arm.md`` shows the computation,
#: ``tests/test_arm_env.py`` repeats it). A power of two, so ``u_max · (u / u_max) == u``.
DEFAULT_ARM_U_MAX = 2048.0
#: Default extra penalty (rad) subtracted from the reward of the step that diverges.
DEFAULT_DIVERGENCE_PENALTY = 1.0e4
#: Keys accepted by ``reset(options=...)``.
ARM_RESET_OPTIONS: tuple[str, ...] = ("x0", "plant", "reference", "disturbance")
_DTYPES: tuple[str, ...] = ("float32", "float64")


def arm_obs_fields(n: int) -> tuple[str, ...]:
    """Names of the observation entries of an ``n``-link arm, in order (see the class docstring)."""
    from .simulate import arm_state_names

    return arm_state_names(n) + tuple(f"q_d_{i + 1}" for i in range(n)) + tuple(f"q_d_dot_{i + 1}" for i in range(n))


def _as_arm(value: Any, n: int | None, where: str = "plant") -> ArmParams:
    if value is None:
        links = 2 if n is None else n
        return ArmParams.stack(*[ArmParams.from_single_link()] * links)
    if isinstance(value, ArmParams):
        arm = value
    elif isinstance(value, Mapping):
        arm = ArmParams.from_mapping(value, where=f"{where} parameters")
    elif isinstance(value, str):
        arm = load_arm(value)
    else:
        raise ConfigError(f"{where} must be ArmParams, a mapping, a preset name or an arm file, "
                          f"got {type(value).__name__}")
    if n is not None and arm.n != n:
        raise ParameterError(f"{where} has {arm.n} links, but n = {n}")
    return arm


def _as_dtype(value: Any) -> np.dtype[Any]:
    try:
        dtype = np.dtype(value)
    except TypeError:
        dtype = None
    if dtype is None or dtype.name not in _DTYPES:
        raise ConfigError(f"dtype must be 'float32' or 'float64', got {value!r}")
    return dtype


def _state(value: ArrayLike, size: int, limit: float, what: str) -> NDArray[np.float64]:
    try:
        arr = np.array(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise ParameterError(f"{what} must be {size} numbers [q, qdot, theta, thetadot], got {value!r}") from None
    if arr.shape != (size,):
        raise ParameterError(f"{what} must have shape ({size},), got {arr.shape}")
    if not np.all(np.isfinite(arr)) or np.any(np.abs(arr) > limit):
        raise ParameterError(f"{what} must be finite with |x_i| <= {limit:g}, got {arr.tolist()}")
    return arr


def _bound(ref: Reference) -> float:
    bound = max(abs(ref.amplitude), abs(ref.start))
    if ref.kind == "sine":
        bound = max(bound, abs(ref.amplitude * ref.omega))
    elif ref.kind == "square":
        bound = max(bound, abs(ref.low))
    elif ref.kind == "quintic":
        bound = max(bound, 1.875 * abs(ref.amplitude - ref.start) / ref.move_time)  # peak velocity
    return bound


class FlexibleJointArmEnv(gym.Env[NDArray[np.floating[Any]], NDArray[np.floating[Any]]]):
    r"""Torque control of the n-link planar flexible-joint arm (``docs/arm.md``).

    ## Description

    ``n`` links in the vertical plane, each driven by a motor through an elastic joint
    (Spong's reduced model). Every control period ``Tc = 0.05 s`` the agent chooses the ``n``
    motor torques; each joint angle ``q_i`` should follow its reference ``q_d_i(t)``. The
    torques are held for the 10 forward-Euler steps of ``dt = 0.005 s`` of one control period
    (zero-order hold), exactly as in :func:`flexjoint.simulate.simulate`. Episodes last
    ``duration`` = 10 s = 200 control steps.

    ## Action space

    ``Box(-1.0, 1.0, shape=(n,), dtype=float32)`` (``dtype="float64"``: float64).

    | index | action | min | max |
    |---|---|---|---|
    | ``i`` (0 … n−1) | normalized torque of motor ``i + 1``; ``u_i = u_max · clip(a_i, -1, 1)`` N·m | -1 | 1 |

    The action is read at its own precision; ``u_max`` (2048 N·m by default, a power of two)
    makes ``u / u_max`` exact, so a float64 action applies any torque exactly. A NaN action
    makes the state non-finite: the episode diverges.

    ## Observation space

    ``Box(-L, L, shape=(6n,), dtype=float32)``, ``L`` = 1e6 (the divergence limit); for
    ``n = 2``:

    | index | observation | name | unit |
    |---|---|---|---|
    | 0 … n−1 | joint angles (``q_1`` from the horizontal, ``q_i`` relative to link ``i − 1``) | ``q_i`` | rad |
    | n … 2n−1 | joint velocities | ``qdot_i`` | rad/s |
    | 2n … 3n−1 | motor angles | ``theta_i`` | rad |
    | 3n … 4n−1 | motor velocities | ``thetadot_i`` | rad/s |
    | 4n … 5n−1 | joint-angle references | ``q_d_i`` | rad |
    | 5n … 6n−1 | reference derivatives | ``q_d_dot_i`` | rad/s |

    (:func:`arm_obs_fields` lists the names.) The arm is simulated in float64
    (:attr:`state`); float32 observations suit Stable-Baselines3 as for the single link.

    ## Reward

    | step | reward (rad) |
    |---|---|
    | step ``n``, applied to the observation at ``t_n = n Tc`` | ``-Σ_i abs(q_d_i(t_n) - q_i(t_n))`` |
    | the step that diverges | the same, minus ``divergence_penalty`` |

    Over the 200 steps of an episode the return is exactly ``-J``, the negated cost of
    :func:`~flexjoint.simulate.simulate` for the same torques.

    ## Starting state

    ``x(0) = x0`` (zero by default: every link horizontal at rest, springs relaxed).
    ``reset(options=...)`` changes one episode: ``"x0"`` (``4n`` numbers), ``"plant"`` (an
    arm of ``n`` links), ``"reference"``, ``"disturbance"``.

    ## Episode end

    | condition | signal |
    |---|---|
    | some state component becomes non-finite or exceeds ``L`` = 1e6 | ``terminated=True``, ``info["diverged"]`` |
    | ``duration / Tc`` control steps (200) | ``truncated=True`` |

    On divergence the observation holds the last valid state. The last observation (at
    ``t_N = duration``) shows the references of the last control instant ``t_{N−1}``.
    Stepping an ended episode raises :class:`~flexjoint.errors.ConfigError`.

    ``info`` is ``{"t": t, "e1": array of q_d_i − q_i, "u": array of the torques applied
    during the step (0 after a reset), "diverged": bool}``.

    ## Seeding

    The disturbance stream is Gymnasium's ``np_random`` (``reset(seed=s)`` seeds it exactly as
    ``numpy.random.default_rng(s)``, the kernel's stream for seed ``s``). The ``uniform``
    disturbance draws ``np_random.uniform(-A, A)`` for each joint's ``(d_l_i, d_m_i)``, joint
    by joint, at every Euler step (an ``(10, n, 2)`` block per control step), or once per
    control step with ``redraw="control"``: the kernel's order, so ``reset(seed=s)``
    reproduces the disturbance of ``simulate(..., seed=s)`` bit for bit. Deterministic
    disturbances act on every joint at the Euler times ``j dt``. Seeds lie in
    ``[0, 2**63 - 1]``.

    ## Arguments

    | keyword | accepts | default |
    |---|---|---|
    | ``n`` | number of links, ≥ 1 | 2 (or the plant's) |
    | ``plant`` | ``ArmParams``, its fields as a mapping, a preset name or an arm file | ``n`` paper joints |
    | ``reference`` | kind name, ``Reference``, mapping, or one per joint (see below) | ``"step"`` |
    | ``disturbance`` | ``"none"``, ``"uniform"``, …, ``Disturbance`` or mapping | ``"none"`` |
    | ``x0`` | initial state, ``4n`` floats | zeros |
    | ``integrator`` | ``"euler"``, ``"rk4"`` or ``"exact"`` | ``"euler"`` |
    | ``u_max`` | torque (N·m) of ``a_i = 1``; ``None``: ``torque_limit`` or 2048 | ``None`` |
    | ``torque_limit`` | actuator limit ``|u_i| ≤ torque_limit`` N·m; ``u_max`` follows it | ``None`` |
    | ``divergence_penalty`` | extra cost (rad) of the diverging step, ≥ 0 | 1e4 |
    | ``duration`` | episode length, s | 10.0 |
    | ``dtype`` | ``"float32"`` or ``"float64"`` (both spaces) | ``"float32"`` |
    | ``render_mode`` | ``None`` or ``"rgb_array"`` (400×400 frame) | ``None`` |

    ``n`` paper joints: the paper's joint ``n`` times in series (for ``n = 2`` the ``two-link``
    preset). A reference given by kind name steps (or moves) joint 1 to 1.0 rad and every
    further joint to 0.5 rad; a :class:`~flexjoint.references.Reference` applies to every
    joint. Invalid arguments raise :class:`~flexjoint.errors.ConfigError` or
    :class:`~flexjoint.errors.ParameterError`.

    ## Version history

    * v0: initial version.

    Examples
    --------
    >>> import gymnasium as gym
    >>> import flexjoint
    >>> env = gym.make("flexjoint/FlexibleJointArm-v0", disturbance="uniform")
    >>> obs, info = env.reset(seed=0)
    >>> obs.shape, env.action_space.shape
    ((12,), (2,))
    """

    metadata: dict[str, Any] = {"render_modes": ["rgb_array"], "render_fps": 20}  # noqa: RUF012

    def __init__(
        self,
        n: int | None = None,
        plant: ArmParams | Mapping[str, Any] | str | None = None,
        reference: Any = "step",
        disturbance: str | Disturbance | Mapping[str, Any] = "none",
        x0: ArrayLike | None = None,
        integrator: str = "euler",
        u_max: float | None = None,
        torque_limit: float | None = None,
        divergence_penalty: float = DEFAULT_DIVERGENCE_PENALTY,
        duration: float = SimConfig().duration,
        dtype: Any = "float32",
        render_mode: str | None = None,
    ) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ConfigError(f"unknown render_mode {render_mode!r}; choose None or 'rgb_array'")
        if n is not None and (isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1):
            raise ConfigError(f"n must be a positive integer (number of links), got {n!r}")
        if not isinstance(integrator, str) or integrator not in INTEGRATORS:
            raise ConfigError(f"unknown integrator {integrator!r}; choose one of {', '.join(INTEGRATORS)}")
        self.config = SimConfig(integrator=integrator, duration=positive("duration", duration))
        self.plant = _as_arm(plant, None if n is None else int(n))
        self.n = self.plant.n
        self.torque_limit = None if torque_limit is None else positive("torque_limit", torque_limit)
        if u_max is None:
            self.u_max = DEFAULT_ARM_U_MAX if self.torque_limit is None else self.torque_limit
        else:
            self.u_max = positive("u_max", u_max)
            if self.torque_limit is not None and self.u_max > self.torque_limit:
                raise ParameterError(f"u_max = {self.u_max:g} N·m exceeds torque_limit = {self.torque_limit:g} N·m; "
                                     "leave u_max unset or choose u_max <= torque_limit")
        self.divergence_penalty = positive("divergence_penalty", divergence_penalty, allow_zero=True)
        self.render_mode = render_mode
        self._dtype = _as_dtype(dtype)
        self._limit = float(self.config.divergence_limit)
        self._dt = float(self.config.dt)
        self._spc = int(self.config.steps_per_control)
        self._tc = self._spc * self._dt  # t_n = n * Tc, as in the kernel
        self._n_control = self.config.n_control
        self._integrate = arm_integrate_for(self.n, integrator)
        self._work = np.empty(arm_step_work_size(self.n))
        self._template = self._episode_spec(reference, disturbance, self.plant, x0)
        limit = self._limit
        self.action_space = spaces.Box(-1.0, 1.0, shape=(self.n,), dtype=self._dtype.type)
        self.observation_space = spaces.Box(
            -limit, limit, shape=(6 * self.n,), dtype=self._dtype.type)
        self._fig: Any = None
        self._parts: dict[str, Any] = {}
        self._start(self._template)

    # ------------------------------------------------------------------ arguments
    def _episode_spec(self, reference: Any, disturbance: Any, plant: ArmParams, x0: Any) -> dict[str, Any]:
        from .simulate import arm_references

        refs = arm_references(reference, self.n)
        for r in refs:
            if _bound(r) > self._limit:
                raise ParameterError(f"reference magnitude {_bound(r):g} exceeds the observation bound {self._limit:g}")
        return {
            "reference": refs, "disturbance": Disturbance.from_name(disturbance), "plant": plant,
            "x0": np.zeros(4 * self.n) if x0 is None else _state(x0, 4 * self.n, self._limit, "x0"),
        }

    @property
    def reference(self) -> tuple[Reference, ...]:
        """The per-joint references of the current episode."""
        return self._spec["reference"]

    @property
    def disturbance(self) -> Disturbance:
        """The disturbance of the current episode."""
        return self._spec["disturbance"]

    @property
    def state(self) -> NDArray[np.float64]:
        """A copy of the current state ``[q, q̇, θ, θ̇]`` (float64)."""
        return self._x.copy()

    @property
    def t(self) -> float:
        """Time of the current observation, s."""
        return self._n * self._tc

    # ------------------------------------------------------------------ internals
    def _start(self, spec: dict[str, Any]) -> None:
        self._spec = spec
        self._p = spec["plant"].to_array()
        self._refs = np.stack([r.to_array() for r in spec["reference"]])
        dist: Disturbance = spec["disturbance"]
        self._dist = dist.to_array()
        a1, a2 = dist.amplitudes
        self._d_low = np.array([-a1, -a2])
        self._d_high = np.array([a1, a2])
        self._x = np.array(spec["x0"], dtype=np.float64)
        self._n = 0
        self._u = np.zeros(self.n)
        self._diverged = False
        self._ended = False
        self._observe()

    def _ref_rows(self, t: float) -> NDArray[np.float64]:
        return np.array([reference_derivatives(t, row)[:2] for row in self._refs])

    def _observe(self) -> NDArray[np.floating[Any]]:
        r = self._ref_rows(min(self._n, self._n_control - 1) * self._tc)
        n = self.n
        self._e1 = r[:, 0] - self._x[:n]
        self._qd = r[:, 0]
        return np.concatenate([self._x, r[:, 0], r[:, 1]]).astype(self._dtype)

    def _info(self) -> dict[str, Any]:
        return {"t": self._n * self._tc, "e1": self._e1.copy(), "u": self._u.copy(), "diverged": self._diverged}

    def _disturbance_block(self, k: int) -> NDArray[np.float64]:
        """``[d_l (n), d_m (n)]`` for the Euler steps of control step ``k``, shape ``(steps, 2n)``."""
        n, spc = self.n, self._spc
        dist = self.disturbance
        d = np.zeros((spc, 2 * n))
        if dist.kind == "none":
            return d
        if dist.kind == "uniform":
            if dist.redraw == "control":
                draws = np.broadcast_to(self.np_random.uniform(self._d_low, self._d_high, size=(n, 2)), (spc, n, 2))
            else:
                draws = self.np_random.uniform(self._d_low, self._d_high, size=(spc, n, 2))
            d[:, :n] = draws[:, :, 0]
            d[:, n:] = draws[:, :, 1]
            return d
        j0 = k * spc
        for i in range(spc):
            d1, d2 = deterministic_disturbance((j0 + i) * self._dt, self._dist)
            d[i, :n] = d1
            d[i, n:] = d2
        return d

    # ------------------------------------------------------------------ API
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[NDArray[np.floating[Any]], dict[str, Any]]:
        """Start an episode; see the class docstring.

        Parameters
        ----------
        seed : int, optional
            Seeds the disturbance stream ``np_random`` (``[0, 2**63 - 1]``); ``None`` continues it.
        options : dict, optional
            ``"x0"``, ``"plant"``, ``"reference"``, ``"disturbance"`` for this episode.

        Returns
        -------
        observation : ndarray, shape (6n,)
        info : dict
        """
        if seed is not None and (isinstance(seed, bool) or not isinstance(seed, (int, np.integer))
                                 or not 0 <= int(seed) <= MAX_SEED):
            raise ParameterError(f"seed must be an integer in [0, 2**63 - 1], got {seed!r}")
        spec = self._template
        if options:
            unknown = sorted(set(options) - set(ARM_RESET_OPTIONS))
            if unknown:
                raise ConfigError(f"unknown reset option(s) {', '.join(map(repr, unknown))}; allowed: "
                                  f"{', '.join(map(repr, ARM_RESET_OPTIONS))}")
            t = self._template
            plant = _as_arm(options["plant"], self.n, "options plant") if "plant" in options else t["plant"]
            spec = self._episode_spec(options.get("reference", t["reference"]),
                                      options.get("disturbance", t["disturbance"]), plant,
                                      options.get("x0", t["x0"]))
        super().reset(seed=None if seed is None else int(seed))
        self._start(spec)
        return self._observe(), self._info()

    def step(
        self, action: NDArray[np.floating[Any]]
    ) -> tuple[NDArray[np.floating[Any]], float, bool, bool, dict[str, Any]]:
        """Apply ``u = u_max · clip(a, -1, 1)`` (per joint) for one control period.

        Returns
        -------
        observation, reward, terminated, truncated, info
            See the class docstring.

        Raises
        ------
        ConfigError
            If the episode has ended (call :meth:`reset`).
        ParameterError
            If the action does not hold ``n`` values.
        """
        if self._ended:
            raise ConfigError(f"the episode ended at t = {self.t:g} s; call reset() first")
        a = np.asarray(action, dtype=np.float64).reshape(-1)
        if a.size != self.n:
            raise ParameterError(f"action must hold {self.n} values (one normalized torque per joint), "
                                 f"got shape {np.shape(action)}")
        u = self.u_max * np.clip(a, -1.0, 1.0)
        reward = 0.0
        for e in self._e1.tolist():  # the kernel's order: joint by joint into the sample's sum
            reward += abs(e)
        reward = -reward
        d = self._disturbance_block(self._n)
        diverged = bool(self._integrate(self._x, u, d, self._p, self._dt, self._limit, self._work))
        self._n += 1
        self._u = u
        self._diverged = diverged
        obs = self._observe()
        if diverged:
            reward -= self.divergence_penalty
        truncated = self._n >= self._n_control
        self._ended = diverged or truncated
        return obs, reward, diverged, truncated, self._info()

    # ------------------------------------------------------------------ rendering
    def render(self) -> NDArray[np.uint8] | None:
        """An RGB frame (``render_mode="rgb_array"``): the links (blue), the reference pose (dashed)."""
        if self.render_mode is None:
            gym.logger.warn('You are calling render method without specifying any render mode. '
                            'Create the environment with render_mode="rgb_array".')
            return None
        if self._fig is None:
            from matplotlib.backends.backend_agg import FigureCanvasAgg
            from matplotlib.figure import Figure

            fig = Figure(figsize=(4, 4), dpi=100)
            FigureCanvasAgg(fig)
            ax = fig.add_axes((0.0, 0.0, 1.0, 1.0))
            reach = 1.15 * float(sum(self.plant.l))
            ax.set_xlim(-reach, reach)
            ax.set_ylim(-reach, reach)
            ax.set_aspect("equal")
            ax.axis("off")
            (ref,) = ax.plot([], [], "--o", color="0.5", lw=2, ms=4)
            (arm,) = ax.plot([], [], "-o", color="tab:blue", lw=5, ms=6, solid_capstyle="round")
            text = ax.text(-0.95 * reach, 0.9 * reach, "", fontsize=9, family="monospace")
            self._fig = fig
            self._parts = {"ref": ref, "arm": arm, "text": text}
        n = self.n
        self._parts["arm"].set_data(*self._chain(self._x[:n]))
        self._parts["ref"].set_data(*self._chain(self._qd))
        self._parts["text"].set_text(f"t = {self.t:6.2f} s")
        canvas = self._fig.canvas
        canvas.draw()
        frame: NDArray[np.uint8] = np.asarray(canvas.buffer_rgba())[..., :3].copy()
        return frame

    def _chain(self, q: Sequence[float] | NDArray[np.float64]) -> tuple[list[float], list[float]]:
        xs, ys = [0.0], [0.0]
        phi = 0.0
        for qi, li in zip(q, self.plant.l, strict=True):
            phi += float(qi)
            xs.append(xs[-1] + li * math.cos(phi))
            ys.append(ys[-1] + li * math.sin(phi))
        return xs, ys

    def close(self) -> None:
        """Release the rendering figure (safe to call twice)."""
        self._fig = None
        self._parts = {}


def register_arm_env() -> None:
    """Register ``flexjoint/FlexibleJointArm-v0`` with Gymnasium (idempotent; called on ``import flexjoint``)."""
    if ARM_ENV_ID in gym.registry:
        return
    gym.register(id=ARM_ENV_ID, entry_point="flexjoint.arm.env:FlexibleJointArmEnv",
                 max_episode_steps=SimConfig().n_control)
