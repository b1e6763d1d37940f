"""Gymnasium environment ``flexjoint/FlexibleJoint-v0``: the flexible-joint plant as an MDP.

The environment contains no formula of the plant: it advances the state with the
compiled per-step API :func:`flexjoint.kernel.integrate` (the very integrator of the
batch simulator), reads the reference with :func:`flexjoint.references.reference_value`
and the deterministic disturbances with the kernel's own function. Driven by the same
torques it reproduces :func:`flexjoint.simulate.simulate` state for state, and its
episode return is ``-J``, the negated cost of docs/method.md §2 (see ``docs/env.md``).

:class:`flexjoint.vector_env.FlexibleJointVectorEnv` steps ``N`` copies in one compiled
call (``gymnasium.make_vec(..., vectorization_mode="vector_entry_point")``); it shares the
argument handling of this module and gives the same numbers.

Importing :mod:`flexjoint` calls :func:`register_envs`; so does Gymnasium's
``"flexjoint:flexjoint/FlexibleJoint-v0"`` module-prefixed id.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from numpy.typing import ArrayLike, NDArray

from ._rng import RANDOMIZE_KEY
from ._validate import as_real, check_keys, positive
from .disturbances import Disturbance
from .errors import ConfigError, ParameterError
from .kernel import INTEGRATORS, _deterministic_disturbance, integrate
from .plant import PLANT_FIELDS, PlantParams
from .references import Reference, reference_value
from .simulate import MAX_SEED, SimConfig

__all__ = [
    "DEFAULT_DIVERGENCE_PENALTY",
    "DEFAULT_U_MAX",
    "ENV_ID",
    "MAX_EPISODE_STEPS",
    "OBS_FIELDS",
    "PLANT_STREAM",
    "RANDOMIZED_FIELDS",
    "RESET_OPTIONS",
    "Episode",
    "FlexibleJointEnv",
    "parse_randomize",
    "register_envs",
    "resolve_u_max",
]

#: Registered id of the environment.
ENV_ID = "flexjoint/FlexibleJoint-v0"
#: Control steps per episode (10 s at Tc = 0.05 s), applied by Gymnasium's TimeLimit.
MAX_EPISODE_STEPS: int = SimConfig().n_control
#: Default torque scale ``u_max`` (N·m), chosen from the pd-pd tuning box
#: ``kp1, kp2 ∈ [0, 150]``: the smallest power of two above the step torque of the box's
#: upper corner at ``t = 0``, ``(kp1 I_l + m g l)(1 + kp2 / k) = 387.5`` N·m (the largest
#: torque any gain set of the box applies to the step from rest), and above the peak torque
#: of the box-optimal gains over a whole episode (288 N·m; 296 N·m at most under the uniform
#: disturbance, 100 seeds). A power of two, so ``u_max * (u / u_max) == u`` exactly.
#: ``docs/env.md`` shows the computation; ``tests/test_env.py`` repeats it.
DEFAULT_U_MAX = 512.0
#: Default extra penalty (rad) subtracted from the reward of the step that diverges.
DEFAULT_DIVERGENCE_PENALTY = 1.0e4
#: Names of the observation entries, in order.
OBS_FIELDS: tuple[str, ...] = ("x1", "x2", "x3", "x4", "x1d", "x1d_dot")
#: Plant parameters a ``randomize`` spread applies to (gravity ``g`` stays fixed), in draw order.
RANDOMIZED_FIELDS: tuple[str, ...] = ("m", "l", "I_l", "I_m", "k", "mu")
#: Indices of :data:`RANDOMIZED_FIELDS` in the packed plant array (``PLANT_FIELDS`` order).
RANDOMIZED_INDEX: tuple[int, ...] = tuple(PLANT_FIELDS.index(f) for f in RANDOMIZED_FIELDS)
#: ``spawn_key`` of the plant-randomization stream: ``SeedSequence(seed, spawn_key=(2,))``,
#: a child of the reset seed independent of the disturbance stream ``SeedSequence(seed)``
#: (the simulator's plant-randomization stream, :class:`flexjoint.scenarios.Randomization`).
PLANT_STREAM = RANDOMIZE_KEY
#: Keys accepted by ``reset(options=...)``.
RESET_OPTIONS: tuple[str, ...] = ("x0", "plant", "randomize", "reference", "disturbance")
#: Observation and action dtypes offered by the ``dtype`` keyword.
DTYPES: tuple[str, ...] = ("float32", "float64")


# ---------------------------------------------------------------------- argument handling
def resolve_u_max(u_max: float | None, torque_limit: float | None) -> float:
    """The torque scale ``u_max`` (N·m) of ``a = 1``, from the two keywords.

    ``u_max=None`` means: the actuator's ``torque_limit`` when one is given (the action
    range is then exactly the actuator's range), else :data:`DEFAULT_U_MAX`. An explicit
    ``u_max`` must be positive and, with a ``torque_limit``, not above it: the action clip
    ``|a| <= 1`` is what enforces the limit.

    Raises
    ------
    ParameterError
        If a value is not a positive finite number, or ``u_max > torque_limit``.
    """
    limit = None if torque_limit is None else positive("torque_limit", torque_limit)
    if u_max is None:
        return DEFAULT_U_MAX if limit is None else limit
    value = positive("u_max", u_max)
    if limit is not None and value > limit:
        raise ParameterError(
            f"u_max = {value:g} N·m exceeds torque_limit = {limit:g} N·m; leave u_max unset "
            "(it then follows the torque limit) or choose u_max <= torque_limit"
        )
    return value


def parse_randomize(value: Any, where: str = "randomize") -> NDArray[np.float64] | None:
    """Spread of each :data:`RANDOMIZED_FIELDS` parameter, as fractions (``None``: off).

    ``value`` is ``None`` (no randomization), a percentage ``p`` in ``[0, 100)`` applied to
    every parameter of :data:`RANDOMIZED_FIELDS`, or a mapping of some of those names to
    their own percentage (the others stay at their nominal value). Each reset then draws
    every parameter as ``nominal · U(1 - p/100, 1 + p/100)``.

    Raises
    ------
    ConfigError
        For a wrong type or an unknown parameter name.
    ParameterError
        For a percentage that is not finite or outside ``[0, 100)``.
    """
    if value is None:
        return None

    def pct(name: str, v: Any) -> float:
        if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)):
            raise ConfigError(f"{name} must be a percentage (a number), got {type(v).__name__} {v!r}")
        out = as_real(name, v)
        if not 0.0 <= out < 100.0:
            raise ParameterError(f"{name} must be a percentage in [0, 100), got {out:g}")
        return out / 100.0

    if isinstance(value, Mapping):
        check_keys(where, value, RANDOMIZED_FIELDS)
        return np.array(
            [pct(f"{where}[{name!r}]", value[name]) if name in value else 0.0 for name in RANDOMIZED_FIELDS]
        )
    if isinstance(value, (str, bytes)) or not np.isscalar(value):
        raise ConfigError(
            f"{where} must be a percentage or a mapping of {', '.join(RANDOMIZED_FIELDS)} to percentages, "
            f"got {type(value).__name__}"
        )
    return np.full(len(RANDOMIZED_FIELDS), pct(where, value))


def _as_plant(value: object, where: str = "plant") -> PlantParams:
    if value is None:
        return PlantParams()
    if isinstance(value, PlantParams):
        return value
    if isinstance(value, Mapping):
        return PlantParams.from_mapping(value, where=f"{where} parameters")
    raise ConfigError(f"{where} must be PlantParams or a mapping, got {type(value).__name__}")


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


def _as_reference(value: Any, limit: float) -> Reference:
    ref = Reference.from_name(value)
    bound = _reference_bound(ref)
    if bound > limit:
        raise ParameterError(f"reference magnitude {bound:g} exceeds the observation bound {limit:g}")
    return ref


def _as_dtype(value: Any) -> np.dtype[Any]:
    try:
        dtype = np.dtype(value)
    except TypeError:
        dtype = None
    if dtype is None or dtype.name not in DTYPES:
        raise ConfigError(f"dtype must be 'float32' or 'float64', got {value!r}")
    return dtype


def _check_seed(seed: Any) -> int | None:
    """``seed`` as an int in the simulator's range ``[0, 2**63 - 1]`` (or ``None``)."""
    if seed is None:
        return None
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)):
        raise ParameterError(f"seed must be an integer, got {type(seed).__name__} {seed!r}")
    if not 0 <= int(seed) <= MAX_SEED:
        raise ParameterError(f"seed must lie in [0, 2**63 - 1], got {int(seed)}")
    return int(seed)


def plant_stream(seed: int) -> np.random.Generator:
    """The plant-randomization stream of reset seed ``seed`` (a child of the seed, see :data:`PLANT_STREAM`)."""
    return np.random.Generator(np.random.PCG64(np.random.SeedSequence(seed, spawn_key=(PLANT_STREAM,))))


@dataclass(frozen=True)
class Settings:
    """The arguments shared by every episode and every copy of a vector env (validated).

    Built by :meth:`from_kwargs` from the environment keywords; see ``docs/env.md``.
    """

    config: SimConfig
    u_max: float
    torque_limit: float | None
    divergence_penalty: float
    dtype: np.dtype[Any]
    render_mode: str | None
    error_limit: float | None = None

    @classmethod
    def from_kwargs(
        cls, *, integrator: Any, u_max: Any, torque_limit: Any, divergence_penalty: Any,
        duration: Any, dtype: Any, render_mode: Any, render_modes: tuple[str, ...], error_limit: Any = None,
    ) -> Settings:
        """Validate the shared keywords (messages name the keyword)."""
        if render_mode is not None and render_mode not in render_modes:
            raise ConfigError(
                f"unknown render_mode {render_mode!r}; choose None or {', '.join(map(repr, render_modes))}"
            )
        if not isinstance(integrator, str):
            raise ConfigError(f"integrator must be a name, got {type(integrator).__name__}")
        return cls(
            config=SimConfig(integrator=integrator, duration=positive("duration", duration)),
            u_max=resolve_u_max(u_max, torque_limit),
            torque_limit=None if torque_limit is None else positive("torque_limit", torque_limit),
            divergence_penalty=positive("divergence_penalty", divergence_penalty, allow_zero=True),
            dtype=_as_dtype(dtype),
            render_mode=render_mode,
            error_limit=None if error_limit is None else positive("error_limit", error_limit),
        )

    @property
    def limit(self) -> float:
        """Divergence limit ``L`` on ``|x_i|`` (also the observation bound)."""
        return float(self.config.divergence_limit)

    @property
    def n_control(self) -> int:
        """Control steps of an episode (``duration / Tc``)."""
        return self.config.n_control

    def spaces(self) -> tuple[spaces.Box, spaces.Box]:
        """``(action_space, observation_space)`` of one environment."""
        limit = self.limit
        action = spaces.Box(-1.0, 1.0, shape=(1,), dtype=self.dtype.type)
        observation = spaces.Box(-limit, limit, shape=(6,), dtype=self.dtype.type)
        return action, observation


@dataclass(frozen=True)
class EpisodeTemplate:
    """What a reset builds an episode from: nominal plant, spread, reference, disturbance, ``x0``."""

    reference: Reference
    disturbance: Disturbance
    plant: PlantParams
    x0: tuple[float, float, float, float]
    spread: tuple[float, ...] | None

    @classmethod
    def build(
        cls, *, reference: Any, disturbance: Any, plant: Any, x0: Any, randomize: Any, limit: float,
        where: str = "",
    ) -> EpisodeTemplate:
        """Validate the per-episode keywords (``where`` prefixes the names in messages)."""
        state = np.zeros(4) if x0 is None else _as_state(x0, limit, f"{where}x0")
        spread = parse_randomize(randomize, f"{where}randomize")
        return cls(
            reference=_as_reference(reference, limit),
            disturbance=Disturbance.from_name(disturbance),
            plant=_as_plant(plant, f"{where}plant"),
            x0=tuple(float(v) for v in state),  # type: ignore[arg-type]
            spread=None if spread is None else tuple(float(v) for v in spread),
        )

    def with_options(self, options: Mapping[str, Any], limit: float) -> EpisodeTemplate:
        """The template with ``reset(options=...)`` applied (validated like the keywords)."""
        if not isinstance(options, Mapping):
            raise ConfigError(f"reset options must be a mapping, got {type(options).__name__}")
        unknown = sorted(set(options) - set(RESET_OPTIONS))
        if unknown:
            raise ConfigError(
                f"unknown reset option(s) {', '.join(map(repr, unknown))}; allowed: "
                f"{', '.join(map(repr, RESET_OPTIONS))}"
            )
        current: dict[str, Any] = {
            "reference": self.reference, "disturbance": self.disturbance, "plant": self.plant,
            "x0": self.x0, "randomize": None,
        }
        spread = self.spread
        current.update(options)
        out = EpisodeTemplate.build(**current, limit=limit, where="options ")
        if "randomize" not in options:
            out = EpisodeTemplate(out.reference, out.disturbance, out.plant, out.x0, spread)
        return out

    @property
    def low_high(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """``(nominal (1 - spread), nominal (1 + spread))`` of :data:`RANDOMIZED_FIELDS`: the uniform bounds."""
        s = np.zeros(len(RANDOMIZED_FIELDS)) if self.spread is None else np.array(self.spread)
        nominal = self.plant.to_array()[list(RANDOMIZED_INDEX)]
        return nominal * (1.0 - s), nominal * (1.0 + s)

    def draw(self, rng: np.random.Generator) -> PlantParams:
        """The episode's plant: the nominal one, or one draw of the spread from ``rng``.

        With a spread, six doubles are drawn: parameter ``i`` of :data:`RANDOMIZED_FIELDS`,
        in that order, becomes ``rng.uniform(nominal_i (1 - s_i), nominal_i (1 + s_i))``.
        The first reset with seed ``s`` draws the plant that
        ``flexjoint.scenarios.Randomization.percent(p).draw(nominal, [s])`` gives (the
        simulator's randomization, same stream and formula).
        """
        if self.spread is None:
            return self.plant
        low, high = self.low_high
        values = self.plant.to_array()
        values[list(RANDOMIZED_INDEX)] = rng.uniform(low, high)
        return PlantParams(**dict(zip(PLANT_FIELDS, values.tolist(), strict=True)))


@dataclass(frozen=True)
class Episode:
    """What the current episode runs.

    Attributes
    ----------
    plant : PlantParams
        The simulated plant (one draw of the spread when the episode is randomized).
    reference : Reference
    disturbance : Disturbance
    x0 : tuple of 4 float
        Initial state (rad, rad/s, rad, rad/s).
    """

    plant: PlantParams
    reference: Reference
    disturbance: Disturbance
    x0: tuple[float, float, float, float]


# ---------------------------------------------------------------------- rendering
class _Renderer:
    """One Matplotlib figure (Agg canvas, no window) drawing frames of the manipulator."""

    def __init__(self) -> None:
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
        (self._ref,) = ax.plot([], [], "--", color="0.4", lw=2, zorder=5)
        (self._link,) = ax.plot([], [], "-", color="tab:blue", lw=6, solid_capstyle="round")
        (self._motor,) = ax.plot([], [], "-", color="tab:red", lw=3)
        self._text = ax.text(-1.25, 1.15, "", fontsize=9, family="monospace")
        self._fig = fig

    def frame(self, x1: float, x3: float, x1d: float, t: float, u: float) -> NDArray[np.uint8]:
        """RGB frame: link (blue) at ``x1``, reference (dashed) at ``x1d``, motor (red) at ``x3``."""
        self._ref.set_data([0.0, math.cos(x1d)], [0.0, math.sin(x1d)])
        self._link.set_data([0.0, math.cos(x1)], [0.0, math.sin(x1)])
        self._motor.set_data([0.0, 0.3 * math.cos(x3)], [0.0, 0.3 * math.sin(x3)])
        self._text.set_text(f"t = {t:6.2f} s   u = {u:8.2f} N·m")
        canvas = self._fig.canvas
        canvas.draw()
        frame: NDArray[np.uint8] = np.asarray(canvas.buffer_rgba())[..., :3].copy()  # type: ignore[attr-defined]
        return frame


class FlexibleJointEnv(gym.Env[NDArray[np.floating[Any]], NDArray[np.floating[Any]]]):
    r"""Torque control of the single-link flexible-joint manipulator (``docs/conventions.md``).

    ## Description

    A motor drives a link through a torsional spring; the agent chooses the motor
    torque every control period ``Tc = 0.05 s`` and the link angle ``x1`` should follow
    a reference ``x1d(t)``. The torque is held for the 10 forward-Euler steps of
    ``dt = 0.005 s`` that make up one control period (zero-order hold), exactly as in
    the paper's simulation and in :func:`flexjoint.simulate.simulate`. Episodes last
    ``duration`` = 10 s = 200 control steps.

    ## Action space

    ``Box(-1.0, 1.0, shape=(1,), dtype=float32)``: the normalized torque ``a``
    (``dtype="float64"`` gives float64 spaces).

    | index | action | min | max |
    |---|---|---|---|
    | 0 | normalized motor torque ``a``; torque ``u = u_max · clip(a, -1, 1)`` N·m | -1 | 1 |

    Actions outside ``[-1, 1]`` are clipped. The action is read at its own precision (a
    float64 array is not rounded to float32), and ``u_max`` (512 N·m by default) is a power
    of two: every float32 action ``a`` gives exactly ``u = 512 a``, and any torque ``u``
    passed as the float64 action ``u / u_max`` is applied exactly, which is how the
    environment reproduces :func:`~flexjoint.simulate.simulate` bit for bit. A NaN
    action makes the state non-finite, i.e. the episode diverges (below).

    ## Observation space

    ``Box(-L, L, shape=(6,), dtype=float32)``, ``L`` = 1e6 (the divergence limit).

    | index | observation | symbol | unit |
    |---|---|---|---|
    | 0 | link angle | x1 | rad |
    | 1 | link angular velocity | x2 | rad/s |
    | 2 | motor angle | x3 | rad |
    | 3 | motor angular velocity | x4 | rad/s |
    | 4 | link-angle reference (see "Episode end" for the last observation) | x1d | rad |
    | 5 | reference derivative | x1d_dot | rad/s |

    float32 because Stable-Baselines3 stores rollout and replay buffers in the
    observation space's dtype and its networks compute in float32 (float64 would double
    the buffers and be cast at every forward pass), as Gymnasium's classic-control
    plants do; the plant is still simulated in float64 (:attr:`state`) and the reward
    computed from the float64 state. ``dtype="float64"`` observes the exact state.

    Angles are not wrapped; ``x1 = 0`` is the horizontal link, gravity pulls towards
    ``x1 = -π/2``. The state never leaves ``[-L, L]`` (a step that would is the
    divergence below), so every observation lies in the space.

    ## Reward

    | step | reward (rad) |
    |---|---|
    | step ``n``, applied to the observation at ``t_n = n Tc`` | ``-abs(x1d(t_n) - x1(t_n))`` |
    | the step that diverges (or whose observation exceeds ``error_limit``) | the same, minus ``divergence_penalty`` |

    The reward of a step is the tracking error **of the observation the action is
    applied to** (from the float64 state), so over the 200 steps of an episode the return
    is exactly ``-J = -Σ_{n=0}^{199} |e1(t_n)|``, the negated cost (``t = 0`` included),
    i.e. ``-simulate(...).cost`` for the same torques.

    ## Starting state

    ``x(0) = x0`` (zero by default; the paper's), deterministic. The first observation
    is ``[x0, x1d(0), x1d_dot(0)]``. ``reset(options=...)`` changes one episode:

    | option | accepts | effect for this episode |
    |---|---|---|
    | ``"x0"`` | 4 finite numbers | initial state |
    | ``"plant"`` | ``PlantParams`` or mapping of its fields | nominal plant |
    | ``"randomize"`` | percentage, mapping name → percentage, or ``None`` | spread of the plant draw |
    | ``"reference"`` | as the ``reference`` keyword | reference |
    | ``"disturbance"`` | as the ``disturbance`` keyword | disturbance |

    With a ``randomize`` spread (keyword: every episode; option: this one) each reset
    draws ``m, l, I_l, I_m, k, mu`` independently as ``nominal · U(1 - p/100, 1 + p/100)``
    from the plant stream of the reset seed; :attr:`episode` tells what the episode runs.

    ## Episode end

    | condition | signal |
    |---|---|
    | some ``x_i`` becomes non-finite or exceeds ``L`` = 1e6 in magnitude | ``terminated=True``, ``info["diverged"]`` |
    | with ``error_limit``: the new observation's ``|e1|`` exceeds it | ``terminated=True`` |
    | ``duration / Tc`` control steps (200) | ``truncated=True`` |

    On divergence the observation holds the last valid state. ``error_limit`` (off by
    default) is for training: ending the episodes whose link strays far from the
    reference keeps an agent's early, violent trials from dominating what it learns
    (without it PPO does not learn this task at all, ``docs/env.md``). The environment
    truncates itself at the end of ``duration`` (Gymnasium's ``TimeLimit``, 200 steps in
    the registration, agrees; a smaller ``max_episode_steps`` ends it earlier). The last
    observation, at ``t_N = duration``, holds the state there and the reference of the
    last control instant ``t_{N-1}``: the observation's reference is evaluated at
    ``min(t, t_{N-1})``. (The paper's step is ``1`` for ``t < 10 s``; evaluated at
    ``t = 10 s`` it would show a 0 the episode never had.) Stepping an ended episode
    raises :class:`~flexjoint.errors.ConfigError`: call :meth:`reset`.

    ``info`` (from ``reset`` and ``step``) is ``{"t": t, "e1": e1, "u": u, "diverged": bool}``:
    the time (s) of the returned observation, its error ``x1d - x1`` (rad; minus its
    absolute value is the next step's reward) and the torque (N·m) applied during the
    step that led to it (0 after a reset).

    ## Seeding

    All randomness derives from the reset seed. The disturbance stream is Gymnasium's
    ``np_random`` (``reset(seed=s)`` seeds it exactly as ``numpy.random.default_rng(s)``,
    the kernel's stream for seed ``s``; a later ``reset()`` without a seed continues it).
    The ``uniform`` disturbance draws ``np_random.uniform(-A, A)`` for ``(d1, d2)`` at every
    Euler step (a ``(10, 2)`` block per control step), or once per control step with
    ``redraw="control"``, in the kernel's order: ``reset(seed=s)`` reproduces the
    disturbance of ``simulate(..., seed=s)`` bit for bit. Deterministic disturbances
    (``step``, ``sine``, ``pulse``) are evaluated at the Euler times ``j dt``. Plant draws
    come from a second stream, ``SeedSequence(s, spawn_key=(2,))``, so randomizing the
    plant leaves the disturbance unchanged. Seeds lie in ``[0, 2**63 - 1]``.

    ## Arguments

    | keyword | accepts | default |
    |---|---|---|
    | ``reference`` | ``"step"``, ``"sine"``, ``"square"``, ``Reference`` or mapping | ``"step"`` |
    | ``disturbance`` | ``"none"``, ``"uniform"``, ... , ``Disturbance`` or mapping | ``"none"`` |
    | ``plant`` | ``PlantParams`` or mapping of its fields | the paper's values |
    | ``x0`` | initial state, 4 floats (rad, rad/s, rad, rad/s) | ``[0, 0, 0, 0]`` |
    | ``integrator`` | ``"euler"`` (the paper's), ``"rk4"`` or ``"exact"`` (ZOH), per ``dt`` step | ``"euler"`` |
    | ``u_max`` | torque (N·m) of the action ``a = 1``, > 0; ``None``: ``torque_limit`` or 512 | ``None`` |
    | ``divergence_penalty`` | extra cost (rad) of the diverging step, >= 0 | 1e4 |
    | ``render_mode`` | ``None`` or ``"rgb_array"`` (400×400 frame, matplotlib) | ``None`` |
    | ``randomize`` | plant spread for every reset: percentage or mapping (see above) | ``None`` |
    | ``torque_limit`` | actuator limit ``|u| <= torque_limit`` N·m; ``u_max`` follows it | ``None`` |
    | ``duration`` | episode length, s (a whole number of ``Tc``) | 10.0 |
    | ``dtype`` | ``"float32"`` or ``"float64"`` (both spaces) | ``"float32"`` |
    | ``error_limit`` | end the episode when ``|e1| > error_limit`` rad (training), > 0 | ``None`` |

    ``reference`` and ``disturbance`` are :class:`~flexjoint.references.Reference` and
    :class:`~flexjoint.disturbances.Disturbance` (``"uniform"`` is the paper's ±10 rad/s²
    redrawn every Euler step). Invalid arguments raise
    :class:`~flexjoint.errors.ConfigError` (names, types, keys) or
    :class:`~flexjoint.errors.ParameterError` (values).

    ## Version history

    * v0: initial version (float32 spaces and ``u_max = 512`` N·m since flexjoint 0.1).

    Examples
    --------
    >>> import gymnasium as gym
    >>> import flexjoint
    >>> env = gym.make("flexjoint/FlexibleJoint-v0", reference="sine", disturbance="uniform")
    >>> obs, info = env.reset(seed=0)
    >>> obs.shape, obs.dtype, info["t"]
    ((6,), dtype('float32'), 0.0)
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
        u_max: float | None = None,
        divergence_penalty: float = DEFAULT_DIVERGENCE_PENALTY,
        render_mode: str | None = None,
        randomize: float | Mapping[str, float] | None = None,
        torque_limit: float | None = None,
        duration: float = SimConfig().duration,
        dtype: Any = "float32",
        error_limit: float | None = None,
    ) -> None:
        settings = Settings.from_kwargs(
            integrator=integrator, u_max=u_max, torque_limit=torque_limit,
            divergence_penalty=divergence_penalty, duration=duration, dtype=dtype,
            render_mode=render_mode, render_modes=tuple(self.metadata["render_modes"]),
            error_limit=error_limit,
        )
        template = EpisodeTemplate.build(
            reference=reference, disturbance=disturbance, plant=plant, x0=x0,
            randomize=randomize, limit=settings.limit,
        )
        self.settings = settings
        self.template = template
        self.config = settings.config
        self.u_max = settings.u_max
        self.torque_limit = settings.torque_limit
        self.divergence_penalty = settings.divergence_penalty
        self.error_limit = settings.error_limit
        self.render_mode = render_mode

        cfg = settings.config
        self._limit = settings.limit
        self._dt = float(cfg.dt)
        self._spc = int(cfg.steps_per_control)
        self._tc = self._spc * self._dt  # t_n = n * Tc, computed as in the kernel
        self._n_control = settings.n_control
        self._integrator = INTEGRATORS.index(cfg.integrator)
        self._dtype = settings.dtype
        self._d_zero = np.zeros((self._spc, 2), dtype=np.float64)
        self.action_space, self.observation_space = settings.spaces()  # type: ignore[assignment]

        self._plant_rng: np.random.Generator | None = None
        self._start(template, template.plant)
        self._renderer: _Renderer | None = None

    # ------------------------------------------------------------------ properties
    @property
    def reference(self) -> Reference:
        """The reference of every episode (``reset`` options may change one)."""
        return self.template.reference

    @property
    def disturbance(self) -> Disturbance:
        """The disturbance of every episode (``reset`` options may change one)."""
        return self.template.disturbance

    @property
    def plant(self) -> PlantParams:
        """The nominal plant (an episode may run a randomized draw: see :attr:`episode`)."""
        return self.template.plant

    @property
    def episode(self) -> Episode:
        """What the current episode runs (plant as drawn, reference, disturbance, ``x0``)."""
        return self._episode

    @property
    def state(self) -> NDArray[np.float64]:
        """A copy of the current state ``[x1, x2, x3, x4]`` (rad, rad/s, rad, rad/s), float64."""
        return self._x.copy()

    @property
    def t(self) -> float:
        """Time of the current observation, s (``n Tc``)."""
        return self._n * self._tc

    @property
    def control_period(self) -> float:
        """Control period ``Tc``, s (one :meth:`step`)."""
        return self._tc

    # ------------------------------------------------------------------ internals
    def _start(self, template: EpisodeTemplate, plant: PlantParams) -> None:
        self._episode = Episode(plant, template.reference, template.disturbance, template.x0)
        self._p = plant.to_array()
        self._ref = template.reference.to_array()
        self._dist = template.disturbance.to_array()
        a1, a2 = template.disturbance.amplitudes
        self._d_low = np.array([-a1, -a2], dtype=np.float64)
        self._d_high = np.array([a1, a2], dtype=np.float64)
        self._x = np.array(template.x0, dtype=np.float64)
        self._n = 0
        self._u = 0.0
        self._diverged = False
        self._ended = False
        self._observe()  # e1 and x1d of the first observation (so step/render work before reset)

    def _observe(self) -> NDArray[np.floating[Any]]:
        t_ref = min(self._n, self._n_control - 1) * self._tc
        x1d, x1d_dot = reference_value(t_ref, self._ref)
        self._e1 = float(x1d - self._x[0])
        self._x1d = float(x1d)
        x = self._x
        return np.array([x[0], x[1], x[2], x[3], x1d, x1d_dot], dtype=self._dtype)

    def _info(self) -> dict[str, Any]:
        return {"t": self._n * self._tc, "e1": self._e1, "u": self._u, "diverged": self._diverged}

    def _disturbance_block(self, n: int) -> NDArray[np.float64]:
        """``(d1, d2)`` for the Euler steps of control step ``n``, shape ``(steps, 2)``."""
        kind = self._episode.disturbance.kind
        if kind == "none":
            return self._d_zero
        if kind == "uniform":
            if self._episode.disturbance.redraw == "control":
                pair = self.np_random.uniform(low=self._d_low, high=self._d_high)
                return np.ascontiguousarray(np.broadcast_to(pair, (self._spc, 2)))
            return self.np_random.uniform(low=self._d_low, high=self._d_high, size=(self._spc, 2))
        d = np.empty((self._spc, 2), dtype=np.float64)
        j0 = n * self._spc
        for i in range(self._spc):
            d[i, 0], d[i, 1] = _deterministic_disturbance((j0 + i) * self._dt, self._dist)
        return d

    # ------------------------------------------------------------------ API
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[NDArray[np.floating[Any]], dict[str, Any]]:
        """Start an episode; see the class docstring.

        Parameters
        ----------
        seed : int, optional
            Seeds the disturbance stream ``np_random`` and the plant stream (integer in
            ``[0, 2**63 - 1]``); ``None`` continues both.
        options : dict, optional
            Changes for this episode only: ``"x0"``, ``"plant"``, ``"randomize"``,
            ``"reference"``, ``"disturbance"`` (validated like the keywords).

        Returns
        -------
        observation : ndarray, shape (6,)
            ``[x1, x2, x3, x4, x1d, x1d_dot]`` at ``t = 0``.
        info : dict
            ``{"t": 0.0, "e1": x1d(0) - x1(0), "u": 0.0, "diverged": False}``.
        """
        seed = _check_seed(seed)
        template = self.template if not options else self.template.with_options(options, self._limit)
        super().reset(seed=seed)
        if seed is not None:
            self._plant_rng = plant_stream(seed)
        elif self._plant_rng is None:
            base = self.np_random_seed
            self._plant_rng = (
                plant_stream(base) if base >= 0
                else np.random.Generator(np.random.PCG64(np.random.SeedSequence(spawn_key=(PLANT_STREAM,))))
            )
        self._start(template, template.draw(self._plant_rng))
        return self._observe(), self._info()

    def step(
        self, action: NDArray[np.floating[Any]]
    ) -> tuple[NDArray[np.floating[Any]], float, bool, bool, dict[str, Any]]:
        """Apply ``u = u_max · clip(a, -1, 1)`` for one control period ``Tc``.

        Parameters
        ----------
        action : array_like, shape (1,)
            Normalized torque ``a`` (read at its own precision).

        Returns
        -------
        observation : ndarray, shape (6,)
            At ``t_{n+1}``.
        reward : float
            ``-|e1(t_n)|`` of the observation the action was applied to (minus the
            divergence penalty on the diverging step).
        terminated : bool
            The state diverged during this step, or the new observation's ``|e1|``
            exceeds ``error_limit``.
        truncated : bool
            The step ends the episode's ``duration``.
        info : dict
            ``{"t", "e1", "u", "diverged"}`` of the returned observation.

        Raises
        ------
        ConfigError
            If the episode has already ended (call :meth:`reset`).
        ParameterError
            If the action does not hold exactly one value.
        """
        if self._ended:
            raise ConfigError(
                f"the episode ended at t = {self._n * self._tc:g} s "
                f"({'diverged' if self._diverged else 'truncated'}); call reset() first"
            )
        a = np.asarray(action, dtype=np.float64)
        if a.size != 1:
            raise ParameterError(
                f"action must hold one value (the normalized torque), got shape {a.shape}"
            )
        u = self.u_max * float(np.clip(a.reshape(-1)[0], -1.0, 1.0))
        reward = -abs(self._e1)
        d = self._disturbance_block(self._n)
        diverged = bool(integrate(self._x, u, d, self._p, self._dt, self._integrator, self._limit))
        self._n += 1
        self._u = u
        self._diverged = diverged
        obs = self._observe()
        terminated = diverged or (self.error_limit is not None and abs(self._e1) > self.error_limit)
        if terminated:
            reward -= self.divergence_penalty
        truncated = self._n >= self._n_control
        self._ended = terminated or truncated
        return obs, float(reward), terminated, truncated, self._info()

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
        if self._renderer is None:
            self._renderer = _Renderer()
        return self._renderer.frame(
            float(self._x[0]), float(self._x[2]), self._x1d, self._n * self._tc, self._u
        )

    def close(self) -> None:
        """Release the rendering figure (safe to call twice)."""
        self._renderer = None


def register_envs() -> None:
    """Register ``flexjoint/FlexibleJoint-v0`` with Gymnasium (idempotent).

    Called on ``import flexjoint`` and by the ``gymnasium.envs`` entry point. The
    registration carries both entry points: ``gymnasium.make`` builds
    :class:`FlexibleJointEnv`, ``gymnasium.make_vec`` (``vectorization_mode`` unset or
    ``"vector_entry_point"``) builds :class:`flexjoint.vector_env.FlexibleJointVectorEnv`.
    """
    if ENV_ID in gym.registry:
        return
    gym.register(
        id=ENV_ID,
        entry_point="flexjoint.env:FlexibleJointEnv",
        vector_entry_point="flexjoint.vector_env:FlexibleJointVectorEnv",
        max_episode_steps=MAX_EPISODE_STEPS,
    )
