"""Native vector environment: ``N`` flexible-joint environments stepped in one compiled call.

``gymnasium.make_vec("flexjoint/FlexibleJoint-v0", num_envs=N)`` (``vectorization_mode``
unset or ``"vector_entry_point"``) returns :class:`FlexibleJointVectorEnv`. Every step of
all ``N`` environments — autoresets, plant draws, disturbance draws, integration,
observations, rewards and flags — runs in one Numba call that releases the GIL. The
per-environment state lives in arrays: the plant state, the control-step counter, the
episode's plant, reference and disturbance, and the 128-bit PCG64 states of the two
random streams (disturbance and plant draws).

It gives exactly the observations, rewards, flags and infos of
``gymnasium.vector.SyncVectorEnv`` over :class:`flexjoint.env.FlexibleJointEnv` (made
with :func:`gymnasium.make`) for the same seeds and actions: the single environment draws
its disturbance from Gymnasium's ``np_random`` = ``numpy.random.default_rng(seed)``, this
one from the kernel's bit-exact compiled copy of that stream; both integrate with
:func:`flexjoint.kernel.integrate`. See ``docs/env.md``.

The compiled pieces it builds on: :func:`flexjoint.kernel.integrate`,
``flexjoint.kernel._deterministic_disturbance`` and :data:`flexjoint.kernel.INTEGRATORS`
(all three through :mod:`flexjoint.env`, whose one ``from .kernel import`` line is the
environments' only dependence on the kernel), :func:`flexjoint._rng.pcg64_seed` /
:func:`flexjoint._rng.pcg64_draw` and :func:`flexjoint.references.reference_value`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numba
import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space
from numpy.typing import ArrayLike, NDArray

from ._rng import pcg64_draw, pcg64_seed
from .disturbances import Disturbance
from .env import (  # the kernel's names come through env.py's one import of flexjoint.kernel
    DEFAULT_DIVERGENCE_PENALTY,
    INTEGRATORS,
    RANDOMIZED_INDEX,
    RESET_OPTIONS,
    Episode,
    EpisodeTemplate,
    Settings,
    _check_seed,
    _deterministic_disturbance,
    _Renderer,
    integrate,
    plant_stream,
)
from .errors import ConfigError, ParameterError
from .plant import PLANT_FIELDS, PlantParams
from .references import REF_ROW, Reference, reference_value
from .simulate import MAX_SEED, SimConfig

__all__ = ["AUTORESET_MODES", "MAX_NUM_ENVS", "FlexibleJointVectorEnv"]

#: Largest ``num_envs`` accepted.
MAX_NUM_ENVS = 1 << 24
#: Autoreset modes, in the compiled kernel's order.
AUTORESET_MODES: tuple[AutoresetMode, ...] = (
    AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP, AutoresetMode.DISABLED,
)
_NEXT, _SAME, _DISABLED = 0, 1, 2
_RAND_IDX = np.array(RANDOMIZED_INDEX, dtype=np.int64)
_MASK64 = (1 << 64) - 1


# ---------------------------------------------------------------------- compiled kernel
@numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _observe(
    i: int, x: NDArray[np.float64], n: NDArray[np.int64], e1: NDArray[np.float64],
    ep_ref: NDArray[np.float64], tc: float, n_last: int, obs: NDArray[Any],
) -> None:  # pragma: no cover - compiled
    """Observation row ``i``; the reference at ``min(n, n_last) Tc`` (as the single env)."""
    nr = n[i] if n[i] <= n_last else n_last
    x1d, x1d_dot = reference_value(nr * tc, ep_ref[i])
    e1[i] = x1d - x[i, 0]
    obs[i, 0] = x[i, 0]
    obs[i, 1] = x[i, 1]
    obs[i, 2] = x[i, 2]
    obs[i, 3] = x[i, 3]
    obs[i, 4] = x1d
    obs[i, 5] = x1d_dot


@numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _reset_one(
    i: int, src_x0: NDArray[np.float64], src_plant: NDArray[np.float64], src_ref: NDArray[np.float64],
    src_dist: NDArray[np.float64], src_rand: NDArray[np.bool_], src_low: NDArray[np.float64],
    src_high: NDArray[np.float64], rand_idx: NDArray[np.int64],
    x: NDArray[np.float64], n: NDArray[np.int64], u: NDArray[np.float64], div: NDArray[np.bool_],
    ended: NDArray[np.bool_], ep_plant: NDArray[np.float64], ep_ref: NDArray[np.float64],
    ep_dist: NDArray[np.float64], plant_rng: NDArray[np.uint64],
) -> None:  # pragma: no cover - compiled
    """Start a new episode of environment ``i`` from row ``i`` of the ``src_*`` arrays.

    With ``src_rand[i]`` the plant is drawn as the single env's ``rng.uniform(low, high)``:
    six doubles ``r`` of the plant stream, parameter ``low + (high - low) r``.
    """
    for k in range(4):
        x[i, k] = src_x0[i, k]
    for k in range(src_plant.shape[1]):
        ep_plant[i, k] = src_plant[i, k]
    for k in range(src_ref.shape[1]):
        ep_ref[i, k] = src_ref[i, k]
    for k in range(src_dist.shape[1]):
        ep_dist[i, k] = src_dist[i, k]
    if src_rand[i]:
        sh, sl, ih, il = plant_rng[i, 0], plant_rng[i, 1], plant_rng[i, 2], plant_rng[i, 3]
        for j in range(rand_idx.shape[0]):
            sh, sl, r = pcg64_draw(sh, sl, ih, il)
            lo = src_low[i, j]
            ep_plant[i, rand_idx[j]] = lo + (src_high[i, j] - lo) * r
        plant_rng[i, 0] = sh
        plant_rng[i, 1] = sl
    n[i] = 0
    u[i] = 0.0
    div[i] = False
    ended[i] = False


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _vector_reset(
    mask: NDArray[np.bool_],
    src_x0: NDArray[np.float64], src_plant: NDArray[np.float64], src_ref: NDArray[np.float64],
    src_dist: NDArray[np.float64], src_rand: NDArray[np.bool_], src_low: NDArray[np.float64],
    src_high: NDArray[np.float64], rand_idx: NDArray[np.int64],
    x: NDArray[np.float64], n: NDArray[np.int64], e1: NDArray[np.float64], u: NDArray[np.float64],
    div: NDArray[np.bool_], ended: NDArray[np.bool_], ep_plant: NDArray[np.float64],
    ep_ref: NDArray[np.float64], ep_dist: NDArray[np.float64], plant_rng: NDArray[np.uint64],
    tc: float, n_last: int, obs: NDArray[Any],
) -> None:  # pragma: no cover - compiled
    """Reset the environments of ``mask`` and write their observations."""
    for i in range(mask.shape[0]):
        if mask[i]:
            _reset_one(i, src_x0, src_plant, src_ref, src_dist, src_rand, src_low, src_high, rand_idx,
                       x, n, u, div, ended, ep_plant, ep_ref, ep_dist, plant_rng)
            _observe(i, x, n, e1, ep_ref, tc, n_last, obs)


@numba.njit(cache=True, nogil=True)
def _seed_streams(
    mask: NDArray[np.bool_], seeds: NDArray[np.uint64], dist_rng: NDArray[np.uint64]
) -> None:  # pragma: no cover - compiled
    """Disturbance stream of environment ``i`` := ``numpy.random.default_rng(seeds[i])``."""
    for i in range(mask.shape[0]):
        if mask[i]:
            dist_rng[i, 0], dist_rng[i, 1], dist_rng[i, 2], dist_rng[i, 3] = pcg64_seed(seeds[i])


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _vector_step(
    actions: NDArray[Any], mode: int,
    x: NDArray[np.float64], n: NDArray[np.int64], e1: NDArray[np.float64], u: NDArray[np.float64],
    div: NDArray[np.bool_], ended: NDArray[np.bool_],
    ep_plant: NDArray[np.float64], ep_ref: NDArray[np.float64], ep_dist: NDArray[np.float64],
    dist_rng: NDArray[np.uint64], plant_rng: NDArray[np.uint64],
    base_x0: NDArray[np.float64], base_plant: NDArray[np.float64], base_ref: NDArray[np.float64],
    base_dist: NDArray[np.float64], base_rand: NDArray[np.bool_], base_low: NDArray[np.float64],
    base_high: NDArray[np.float64], rand_idx: NDArray[np.int64], d: NDArray[np.float64],
    dt: float, tc: float, integrator: int, limit: float, n_last: int, horizon: int,
    u_max: float, penalty: float, error_limit: float,
    obs: NDArray[Any], reward: NDArray[np.float64], terminated: NDArray[np.bool_],
    truncated: NDArray[np.bool_], final_obs: NDArray[Any], final: NDArray[np.float64],
    done: NDArray[np.bool_],
) -> None:  # pragma: no cover - compiled
    """One control period of every environment (see :class:`FlexibleJointVectorEnv`).

    ``mode`` 0 (next step): an environment that ended on the previous call is reset
    instead of stepped (reward 0, flags False). ``mode`` 1 (same step): an environment
    that ends is reset at once; ``final_obs[i]`` and ``final[i] = (t, e1, u, diverged)``
    keep its last observation and info, ``done[i]`` marks it. ``mode`` 2: never reset.
    """
    spc = d.shape[0]
    for i in range(x.shape[0]):
        done[i] = False
        if mode == 0 and ended[i]:
            _reset_one(i, base_x0, base_plant, base_ref, base_dist, base_rand, base_low, base_high, rand_idx,
                       x, n, u, div, ended, ep_plant, ep_ref, ep_dist, plant_rng)
            _observe(i, x, n, e1, ep_ref, tc, n_last, obs)
            reward[i] = 0.0
            terminated[i] = False
            truncated[i] = False
            continue
        a = float(actions[i])
        if a > 1.0:
            a = 1.0
        elif a < -1.0:
            a = -1.0
        ui = u_max * a
        rew = -abs(e1[i])
        kind = int(ep_dist[i, 0])
        if kind == 1:
            sh, sl, ih, il = dist_rng[i, 0], dist_rng[i, 1], dist_rng[i, 2], dist_rng[i, 3]
            a1 = ep_dist[i, 1]
            a2 = ep_dist[i, 2]
            w1 = a1 - (-a1)
            w2 = a2 - (-a2)
            if ep_dist[i, 3] != 0.0:
                sh, sl, r1 = pcg64_draw(sh, sl, ih, il)
                sh, sl, r2 = pcg64_draw(sh, sl, ih, il)
                d1 = -a1 + w1 * r1
                d2 = -a2 + w2 * r2
                for k in range(spc):
                    d[k, 0] = d1
                    d[k, 1] = d2
            else:
                for k in range(spc):
                    sh, sl, r1 = pcg64_draw(sh, sl, ih, il)
                    sh, sl, r2 = pcg64_draw(sh, sl, ih, il)
                    d[k, 0] = -a1 + w1 * r1
                    d[k, 1] = -a2 + w2 * r2
            dist_rng[i, 0] = sh
            dist_rng[i, 1] = sl
        elif kind == 0:
            for k in range(spc):
                d[k, 0] = 0.0
                d[k, 1] = 0.0
        else:
            j0 = n[i] * spc
            for k in range(spc):
                d[k, 0], d[k, 1] = _deterministic_disturbance((j0 + k) * dt, ep_dist[i])
        dv = integrate(x[i], ui, d, ep_plant[i], dt, integrator, limit)
        n[i] += 1
        u[i] = ui
        div[i] = dv
        _observe(i, x, n, e1, ep_ref, tc, n_last, obs)
        te = dv or abs(e1[i]) > error_limit
        if te:
            rew -= penalty
        tr = n[i] >= horizon
        reward[i] = rew
        terminated[i] = te
        truncated[i] = tr
        ended[i] = te or tr
        if mode == 1 and ended[i]:
            for k in range(obs.shape[1]):
                final_obs[i, k] = obs[i, k]
            final[i, 0] = n[i] * tc
            final[i, 1] = e1[i]
            final[i, 2] = ui
            final[i, 3] = 1.0 if dv else 0.0
            done[i] = True
            _reset_one(i, base_x0, base_plant, base_ref, base_dist, base_rand, base_low, base_high, rand_idx,
                       x, n, u, div, ended, ep_plant, ep_ref, ep_dist, plant_rng)
            _observe(i, x, n, e1, ep_ref, tc, n_last, obs)


# ---------------------------------------------------------------------- per-env arguments
def _pcg64_words(rng: np.random.Generator) -> tuple[int, int, int, int]:
    """``(state_hi, state_lo, inc_hi, inc_lo)`` of a PCG64 generator (the kernel's layout)."""
    state = rng.bit_generator.state["state"]
    st, inc = int(state["state"]), int(state["inc"])
    return st >> 64, st & _MASK64, inc >> 64, inc & _MASK64


def _per_env(name: str, value: Any, num_envs: int, single: Any) -> list[Any]:
    """``value`` for each environment: one value for all, or a list/tuple of ``num_envs``."""
    if single(value):
        return [value] * num_envs
    if isinstance(value, (list, tuple)):
        if len(value) != num_envs:
            raise ConfigError(
                f"{name} must be one value or a sequence of num_envs = {num_envs} values, got {len(value)}"
            )
        return list(value)
    return [value] * num_envs  # let the single-value validation name the problem


def _single_signal(value: Any) -> bool:
    return isinstance(value, (str, Reference, Disturbance, Mapping))


def _single_plant(value: Any) -> bool:
    return value is None or isinstance(value, (PlantParams, Mapping))


def _x0_rows(name: str, value: Any, num_envs: int) -> list[Any]:
    if value is None:
        return [None] * num_envs
    arr = np.asarray(value, dtype=object) if not isinstance(value, np.ndarray) else value
    if arr.ndim == 2:
        if arr.shape[0] != num_envs:
            raise ParameterError(
                f"{name} must have shape (4,) or (num_envs, 4) = ({num_envs}, 4), got {arr.shape}"
            )
        return list(np.asarray(value))
    return [value] * num_envs


def _templates(
    num_envs: int, limit: float, *, reference: Any, disturbance: Any, plant: Any, x0: Any, randomize: Any,
) -> list[EpisodeTemplate]:
    refs = _per_env("reference", reference, num_envs, _single_signal)
    dists = _per_env("disturbance", disturbance, num_envs, _single_signal)
    plants = _per_env("plant", plant, num_envs, _single_plant)
    x0s = _x0_rows("x0", x0, num_envs)
    cache: dict[tuple[int, ...], EpisodeTemplate] = {}
    out = []
    for r, dd, p, s in zip(refs, dists, plants, x0s, strict=True):
        key = (id(r), id(dd), id(p), id(s)) if not isinstance(s, np.ndarray) else ()
        tpl = cache.get(key) if key else None
        if tpl is None:
            tpl = EpisodeTemplate.build(reference=r, disturbance=dd, plant=p, x0=s, randomize=randomize,
                                        limit=limit)
            if key:
                cache[key] = tpl
        out.append(tpl)
    return out


def _option_templates(
    options: Mapping[str, Any], base: list[EpisodeTemplate], limit: float
) -> list[EpisodeTemplate]:
    """The reset templates of every environment with ``options`` applied (per env or shared)."""
    num_envs = len(base)
    unknown = sorted(set(options) - set(RESET_OPTIONS))
    if unknown:
        raise ConfigError(
            f"unknown reset option(s) {', '.join(map(repr, unknown))}; allowed: "
            f"{', '.join(map(repr, RESET_OPTIONS))} (and 'reset_mask')"
        )
    columns: dict[str, list[Any]] = {}
    for key, value in options.items():
        if key in ("reference", "disturbance"):
            columns[key] = _per_env(f"options {key!r}", value, num_envs, _single_signal)
        elif key == "plant":
            columns[key] = _per_env("options 'plant'", value, num_envs, _single_plant)
        elif key == "x0":
            columns[key] = _x0_rows("options 'x0'", value, num_envs)
        else:
            columns[key] = _per_env("options 'randomize'", value, num_envs,
                                    lambda v: v is None or isinstance(v, (int, float, np.number, Mapping)))
    cache: dict[tuple[int, ...], EpisodeTemplate] = {}
    out = []
    for i, tpl in enumerate(base):
        opts = {k: col[i] for k, col in columns.items()}
        ident = (id(tpl), *(id(v) for v in opts.values()))
        if ident not in cache:
            cache[ident] = tpl.with_options(opts, limit)
        out.append(cache[ident])
    return out


class _Arrays:
    """Packed per-environment episode templates (the compiled kernel's ``src`` arrays)."""

    def __init__(self, templates: list[EpisodeTemplate]) -> None:
        n = len(templates)
        self.x0 = np.empty((n, 4))
        self.plant = np.empty((n, len(PLANT_FIELDS)))
        self.ref = np.empty((n, REF_ROW))
        self.dist = np.empty((n, 6))
        self.rand = np.zeros(n, dtype=np.bool_)
        self.low = np.ones((n, len(RANDOMIZED_INDEX)))
        self.high = np.ones((n, len(RANDOMIZED_INDEX)))
        packed: dict[int, tuple[NDArray[np.float64], ...]] = {}
        for i, tpl in enumerate(templates):
            rows = packed.get(id(tpl))
            if rows is None:
                low, high = tpl.low_high
                rows = (np.array(tpl.x0), tpl.plant.to_array(), tpl.reference.to_array(),
                        tpl.disturbance.to_array(), low, high)
                packed[id(tpl)] = rows
            self.x0[i], self.plant[i], self.ref[i], self.dist[i], self.low[i], self.high[i] = rows
            self.rand[i] = tpl.spread is not None


class FlexibleJointVectorEnv(VectorEnv[NDArray[np.floating[Any]], NDArray[np.floating[Any]], NDArray[Any]]):
    r"""``num_envs`` copies of :class:`flexjoint.env.FlexibleJointEnv`, stepped in one compiled call.

    Parameters
    ----------
    num_envs : int
        Number of environments ``N`` (>= 1).
    max_episode_steps : int, optional
        Truncate every episode after this many steps (what ``gymnasium.make``'s
        ``TimeLimit`` does; :func:`gymnasium.make_vec` passes the registration's 200).
        The environment's own ``duration`` truncates it in any case.
    autoreset_mode : {"NextStep", "SameStep", "Disabled"} or AutoresetMode
        Gymnasium's autoreset modes; the default, next step, is Gymnasium's: an
        environment that ended is reset by the following :meth:`step` (whose action for
        it is ignored; reward 0, flags False). ``"SameStep"`` resets it in the step that
        ends it and puts the last observation in ``info["final_obs"]`` and its info in
        ``info["final_info"]``. ``"Disabled"``: reset ended environments yourself with
        ``reset(options={"reset_mask": mask})``; stepping one raises ``ConfigError``.
    **kwargs
        Every keyword of :class:`~flexjoint.env.FlexibleJointEnv` (``reference``,
        ``disturbance``, ``plant``, ``x0``, ``integrator``, ``u_max``,
        ``divergence_penalty``, ``render_mode``, ``randomize``, ``torque_limit``,
        ``duration``, ``dtype``, ``error_limit``). ``reference``, ``disturbance`` and ``plant`` also take a
        list of ``N`` values (one per environment), ``x0`` an array of shape ``(N, 4)``.

    Notes
    -----
    ``reset(seed=s)`` seeds environment ``i`` with ``s + i`` (a list gives one seed per
    environment; ``None`` continues the streams, or seeds them from fresh entropy the
    first time), exactly as :class:`gymnasium.vector.SyncVectorEnv` seeds its
    sub-environments. ``reset(options=...)`` takes the single environment's options,
    each one value for all or one per environment, plus ``"reset_mask"`` (a boolean
    array: reset only those). Options hold for the episode they start; autoresets use
    the constructor's values (and draw a new plant when ``randomize`` is set).

    ``info`` holds ``"t"``, ``"e1"``, ``"u"`` and ``"diverged"`` arrays with Gymnasium's
    ``"_t"`` … masks, as :class:`~gymnasium.vector.SyncVectorEnv` builds them.

    Examples
    --------
    >>> import gymnasium as gym
    >>> import numpy as np
    >>> import flexjoint
    >>> envs = gym.make_vec("flexjoint/FlexibleJoint-v0", num_envs=4, disturbance="uniform")
    >>> obs, info = envs.reset(seed=0)
    >>> obs.shape, obs.dtype
    ((4, 6), dtype('float32'))
    >>> obs, reward, terminated, truncated, info = envs.step(np.zeros((4, 1), dtype=np.float32))
    >>> reward.tolist()
    [-1.0, -1.0, -1.0, -1.0]
    >>> envs.close()
    """

    metadata: dict[str, Any] = {  # noqa: RUF012 - Gymnasium's convention
        "render_modes": ["rgb_array"],
        "render_fps": 20,
        "autoreset_mode": AutoresetMode.NEXT_STEP,
    }

    def __init__(
        self,
        num_envs: int = 1,
        *,
        max_episode_steps: int | None = None,
        autoreset_mode: str | AutoresetMode = AutoresetMode.NEXT_STEP,
        reference: Any = "step",
        disturbance: Any = "none",
        plant: Any = None,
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
        super().__init__()
        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)) or not (
            1 <= num_envs <= MAX_NUM_ENVS
        ):
            raise ParameterError(f"num_envs must be an integer in [1, {MAX_NUM_ENVS}], got {num_envs!r}")
        self.num_envs = int(num_envs)
        try:
            mode = autoreset_mode if isinstance(autoreset_mode, AutoresetMode) else AutoresetMode(autoreset_mode)
        except ValueError:
            raise ConfigError(
                f"unknown autoreset_mode {autoreset_mode!r}; choose one of "
                f"{', '.join(repr(m.value) for m in AUTORESET_MODES)}"
            ) from None
        self.autoreset_mode = mode
        self._mode = AUTORESET_MODES.index(mode)
        settings = Settings.from_kwargs(
            integrator=integrator, u_max=u_max, torque_limit=torque_limit,
            divergence_penalty=divergence_penalty, duration=duration, dtype=dtype,
            render_mode=render_mode, render_modes=tuple(self.metadata["render_modes"]),
            error_limit=error_limit,
        )
        horizon = settings.n_control
        if max_episode_steps is not None:
            if isinstance(max_episode_steps, bool) or not isinstance(max_episode_steps, (int, np.integer)) \
                    or max_episode_steps < 1:
                raise ParameterError(f"max_episode_steps must be a positive integer, got {max_episode_steps!r}")
            horizon = min(horizon, int(max_episode_steps))
        self.max_episode_steps = None if max_episode_steps is None else int(max_episode_steps)
        self.settings = settings
        self.u_max = settings.u_max
        self.torque_limit = settings.torque_limit
        self.divergence_penalty = settings.divergence_penalty
        self.error_limit = settings.error_limit
        self._error_limit = math.inf if settings.error_limit is None else settings.error_limit
        self.render_mode = render_mode
        self.metadata = {**type(self).metadata, "autoreset_mode": mode}

        self.templates = _templates(
            self.num_envs, settings.limit, reference=reference, disturbance=disturbance, plant=plant, x0=x0,
            randomize=randomize,
        )
        self.single_action_space, self.single_observation_space = settings.spaces()
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)

        cfg = settings.config
        n = self.num_envs
        self._dt = float(cfg.dt)
        spc = int(cfg.steps_per_control)
        self._tc = spc * self._dt  # as the single env and the kernel
        self._integrator = INTEGRATORS.index(cfg.integrator)
        self._limit = settings.limit
        self._n_last = settings.n_control - 1
        self._horizon = horizon
        self._dtype = settings.dtype
        self._base = _Arrays(self.templates)
        self._x = np.zeros((n, 4))
        self._n = np.zeros(n, dtype=np.int64)
        self._e1 = np.zeros(n)
        self._u = np.zeros(n)
        self._div = np.zeros(n, dtype=np.bool_)
        self._ended = np.zeros(n, dtype=np.bool_)
        self._ep_plant = self._base.plant.copy()
        self._ep_ref = self._base.ref.copy()
        self._ep_dist = self._base.dist.copy()
        self._dist_rng = np.zeros((n, 4), dtype=np.uint64)
        self._plant_rng = np.zeros((n, 4), dtype=np.uint64)
        self._seeded = np.zeros(n, dtype=np.bool_)
        self._d = np.zeros((spc, 2))
        self._obs = np.zeros((n, 6), dtype=self._dtype)
        self._final_obs = np.zeros((n, 6), dtype=self._dtype)
        self._final = np.zeros((n, 4))
        self._done = np.zeros(n, dtype=np.bool_)
        self._has_reset = False
        #: Templates of the environments whose current episode came from reset options.
        self._custom: dict[int, EpisodeTemplate] = {}
        self._renderer: _Renderer | None = None

    # ------------------------------------------------------------------ helpers
    def _check_open(self) -> None:
        if self.closed:
            raise ConfigError("the vector environment is closed; make a new one")

    def _seed_list(self, seed: Any) -> list[int | None]:
        """Validated seed of each environment (``None``: continue its streams)."""
        n = self.num_envs
        if seed is None:
            return [None] * n
        if isinstance(seed, (int, np.integer)) and not isinstance(seed, bool):
            first = _check_seed(seed)
            assert first is not None
            _check_seed(first + n - 1)
            return [first + i for i in range(n)]
        if isinstance(seed, (list, tuple)):
            if len(seed) != n:
                raise ParameterError(f"a list of seeds must hold num_envs = {n} seeds, got {len(seed)}")
            return [_check_seed(s) for s in seed]
        raise ParameterError(f"seed must be None, an integer or a list of num_envs integers, got {seed!r}")

    def _seed(self, seed: Any, mask: NDArray[np.bool_]) -> None:
        """Seed the streams of the environments of ``mask`` (as ``Env.reset(seed=...)`` does)."""
        seeds = self._seed_list(seed)
        sel = np.zeros(self.num_envs, dtype=np.bool_)
        values = np.zeros(self.num_envs, dtype=np.uint64)
        fresh: np.random.Generator | None = None
        for i in np.flatnonzero(mask):
            s = seeds[i]
            if s is None:
                if self._seeded[i]:
                    continue  # both streams continue
                fresh = fresh or np.random.default_rng()
                s = int(fresh.integers(0, MAX_SEED, endpoint=True))
            sel[i] = True
            values[i] = s
            self._plant_rng[i] = _pcg64_words(plant_stream(s))
        if sel.any():
            _seed_streams(sel, values, self._dist_rng)
            self._seeded |= sel

    def _info(self, mask: NDArray[np.bool_] | None = None) -> dict[str, Any]:
        n = self.num_envs
        t = self._n * self._tc
        if mask is None:
            ones = np.ones(n, dtype=np.bool_)
            return {"t": t, "_t": ones, "e1": self._e1.copy(), "_e1": ones.copy(), "u": self._u.copy(),
                    "_u": ones.copy(), "diverged": self._div.copy(), "_diverged": ones.copy()}
        keep = mask.copy()
        return {
            "t": np.where(keep, t, 0.0), "_t": keep, "e1": np.where(keep, self._e1, 0.0), "_e1": keep.copy(),
            "u": np.where(keep, self._u, 0.0), "_u": keep.copy(),
            "diverged": keep & self._div, "_diverged": keep.copy(),
        }

    # ------------------------------------------------------------------ API
    def reset(
        self, *, seed: int | list[int | None] | None = None, options: dict[str, Any] | None = None,
    ) -> tuple[NDArray[np.floating[Any]], dict[str, Any]]:
        """Reset every environment (or those of ``options["reset_mask"]``).

        Parameters
        ----------
        seed : int, list of int or None, optional
            ``s`` seeds environment ``i`` with ``s + i``; a list gives each its seed
            (``None`` entries continue); ``None`` continues every stream.
        options : dict, optional
            The single environment's reset options (one value for all or one per
            environment) and ``"reset_mask"``, a boolean array of shape ``(num_envs,)``.

        Returns
        -------
        observations : ndarray, shape (num_envs, 6)
        info : dict of ndarray
            ``"t"``, ``"e1"``, ``"u"``, ``"diverged"`` and their ``"_"`` masks.
        """
        self._check_open()
        n = self.num_envs
        options = dict(options) if options else {}
        mask = np.ones(n, dtype=np.bool_)
        partial = "reset_mask" in options
        if partial:
            reset_mask = options.pop("reset_mask")
            if not isinstance(reset_mask, np.ndarray) or reset_mask.dtype != np.bool_ or reset_mask.shape != (n,):
                raise ConfigError(f"options['reset_mask'] must be a boolean numpy array of shape ({n},)")
            if not reset_mask.any():
                raise ConfigError("options['reset_mask'] must select at least one environment")
            mask = reset_mask.copy()
        templates = self.templates if not options else _option_templates(options, self.templates, self._limit)
        src = self._base if templates is self.templates else _Arrays(templates)
        self._seed(seed, mask)
        _vector_reset(
            mask, src.x0, src.plant, src.ref, src.dist, src.rand, src.low, src.high, _RAND_IDX,
            self._x, self._n, self._e1, self._u, self._div, self._ended, self._ep_plant, self._ep_ref,
            self._ep_dist, self._plant_rng, self._tc, self._n_last, self._obs,
        )
        self._has_reset = True
        for i in np.flatnonzero(mask):
            if templates is self.templates:
                self._custom.pop(int(i), None)
            else:
                self._custom[int(i)] = templates[i]
        return self._obs.copy(), self._info(mask if partial else None)

    def step(
        self, actions: ArrayLike
    ) -> tuple[NDArray[np.floating[Any]], NDArray[np.float64], NDArray[np.bool_], NDArray[np.bool_], dict[str, Any]]:
        """Step every environment one control period with ``actions`` of shape ``(num_envs, 1)``.

        Returns
        -------
        observations : ndarray, shape (num_envs, 6)
        rewards : ndarray of float64, shape (num_envs,)
        terminated, truncated : ndarray of bool, shape (num_envs,)
        info : dict of ndarray
            As in :meth:`reset`; with ``"SameStep"`` also ``"final_obs"`` and ``"final_info"``.
        """
        self._check_open()
        if not self._has_reset:
            raise ConfigError("call reset() before step()")
        a = np.asarray(actions)
        if a.dtype != np.float32 and a.dtype != np.float64:
            try:
                a = a.astype(np.float64)
            except (TypeError, ValueError):
                raise ParameterError(f"actions must be numbers, got {a.dtype}") from None
        n = self.num_envs
        if a.size != n or (a.ndim > 1 and a.shape[-1] != 1) or a.ndim > 2:
            raise ParameterError(f"actions must have shape ({n}, 1), got {a.shape}")
        a = np.ascontiguousarray(a.reshape(n))
        if self._mode == _DISABLED and self._ended.any():
            idx = np.flatnonzero(self._ended)
            raise ConfigError(
                f"environment(s) {idx[:10].tolist()} ended and autoreset is disabled; reset them with "
                "reset(options={'reset_mask': mask})"
            )
        obs = self._obs
        reward = np.empty(n)
        terminated = np.empty(n, dtype=np.bool_)
        truncated = np.empty(n, dtype=np.bool_)
        b = self._base
        restarting = self._ended.copy() if self._custom and self._mode == _NEXT else None
        _vector_step(
            a, self._mode, self._x, self._n, self._e1, self._u, self._div, self._ended,
            self._ep_plant, self._ep_ref, self._ep_dist, self._dist_rng, self._plant_rng,
            b.x0, b.plant, b.ref, b.dist, b.rand, b.low, b.high, _RAND_IDX, self._d,
            self._dt, self._tc, self._integrator, self._limit, self._n_last, self._horizon,
            self.u_max, self.divergence_penalty, self._error_limit,
            obs, reward, terminated, truncated, self._final_obs, self._final, self._done,
        )
        if self._custom:  # an autoreset ends an options episode: back to the constructor's values
            restarted = restarting if restarting is not None else self._done
            for i in np.flatnonzero(restarted):
                self._custom.pop(int(i), None)
        info = self._info()
        if self._mode == _SAME and self._done.any():
            done = self._done.copy()
            final_obs = np.full(n, None, dtype=object)
            for i in np.flatnonzero(done):
                final_obs[i] = self._final_obs[i].copy()
            f = self._final
            info["final_obs"] = final_obs
            info["_final_obs"] = done
            info["final_info"] = {
                "t": np.where(done, f[:, 0], 0.0), "_t": done.copy(),
                "e1": np.where(done, f[:, 1], 0.0), "_e1": done.copy(),
                "u": np.where(done, f[:, 2], 0.0), "_u": done.copy(),
                "diverged": done & (f[:, 3] != 0.0), "_diverged": done.copy(),
            }
            info["_final_info"] = done.copy()
        return obs.copy(), reward, terminated, truncated, info

    # ------------------------------------------------------------------ inspection
    @property
    def state(self) -> NDArray[np.float64]:
        """A copy of the states, shape ``(num_envs, 4)`` (float64)."""
        return self._x.copy()

    @property
    def control_period(self) -> float:
        """Control period ``Tc``, s (one :meth:`step`)."""
        return self._tc

    def episode(self, i: int) -> Episode:
        """What the current episode of environment ``i`` runs (as :attr:`FlexibleJointEnv.episode`)."""
        if isinstance(i, bool) or not isinstance(i, (int, np.integer)) or not 0 <= i < self.num_envs:
            raise ParameterError(f"environment index must be an integer in [0, {self.num_envs - 1}], got {i!r}")
        plant = PlantParams(**dict(zip(PLANT_FIELDS, self._ep_plant[i].tolist(), strict=True)))
        tpl = self._custom.get(int(i), self.templates[i])
        return Episode(plant, tpl.reference, tpl.disturbance, tpl.x0)

    def render(self) -> tuple[NDArray[np.uint8], ...] | None:
        """One RGB frame per environment (``render_mode="rgb_array"``), as ``SyncVectorEnv``."""
        self._check_open()
        if self.render_mode is None:
            return None
        if self._renderer is None:
            self._renderer = _Renderer()
        frames = []
        for i in range(self.num_envs):
            nr = min(int(self._n[i]), self._n_last)
            x1d, _ = reference_value(nr * self._tc, self._ep_ref[i])
            frames.append(self._renderer.frame(float(self._x[i, 0]), float(self._x[i, 2]), float(x1d),
                                               float(self._n[i] * self._tc), float(self._u[i])))
        return tuple(frames)

    def close_extras(self, **kwargs: Any) -> None:
        """Release the rendering figure."""
        self._renderer = None
