"""Search spaces (docs/method.md §5): which gains a study tunes, over which box, and which are fixed.

A :class:`SearchSpace` names a controller, the **free** parameters with their bounds
(``lower < upper``) and the **fixed** parameters with their values. Parameter names are the
controller family's packed names: :data:`flexjoint.controllers.GAIN_FIELDS` names (``kp1``,
``flr1_kp_l``, …) for the paper's controllers, the family's ``param_names`` for the others
(``log10_q1`` … of ``lqr``, ``omega1`` … of ``feedback-linearization``, ``kp_s, kd_s, kv``
of ``composite``: docs/baselines.md); together the free and fixed parameters must be
exactly the parameters the controller uses.

Defaults (:func:`default_space`), from docs/method.md §5:

===========================  ===================  =========================================
parameter                    default box          note
===========================  ===================  =========================================
``kp1``, ``kp2``             [0, 150]             cascaded PD (stage 1)
``kd1``, ``kd2``             [0, 30]              cascaded PD (stage 1)
``flrN_kp_l``                [0.1, 20]            Δkp NB singleton (stage 2, ablations)
``flrN_kp_u``                [-20, -0.1]          Δkp PB singleton
``flrN_kd_l``                [0.1, 5]             Δkd NB singleton
``flrN_kd_u``                [-5, -0.1]           Δkd PB singleton
``kp``                       [0, 150]             single PD
``kd``                       [0, 30]              single PD
``flrN_blur``                [0, 0.6]             IT2 footprint blur β (both inputs)
``flrN_height``              [0.4, 1]             IT2 lower height h (both inputs)
===========================  ===================  =========================================

Interval type-2 regulators (docs/type2.md) add their footprint: :func:`with_footprint` fixes
each used regulator's type code ``flrN_it2`` (1: Karnik–Mendel, 2: Nie–Tan) and frees (or
fixes) one blur ``flrN_blur`` and one lower height ``flrN_height`` per regulator, shared by
its two inputs; per-input names (``flrN_blur_e``, ``flrN_blur_de``, ``flrN_height_e``,
``flrN_height_de``) may be given instead. The box contains the type-1 regulator
(``β = 0, h = 1``).

The classical baselines' default boxes (and the parameters they hold fixed) come from their
families (``ControllerFamily.search_bounds``, ``search_fixed``; docs/baselines.md).

Examples
--------
>>> from flexjoint.tuning import default_space, flr_space
>>> default_space("pd-pd").names
('kp1', 'kd1', 'kp2', 'kd2')
>>> s = flr_space("fuzzy-fuzzy", {"kp1": 52.19, "kd1": 10.18, "kp2": 144.5, "kd2": 8.636})
>>> s.dim, s.fixed["kp1"]
(8, 52.19)
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import tomllib
from numpy.typing import NDArray

from .._validate import as_real, check_keys
from ..controllers import (
    CASCADE,
    CASCADE_PARAMS,
    FOU_SHARED,
    FOU_TYPE1,
    GAIN_FIELDS,
    USES_FLR,
    ControllerSpec,
    it2_code,
)
from ..errors import ConfigError
from ..families import ControllerFamily, controller_family

__all__ = [
    "DEFAULT_BOUNDS",
    "STAGE1_GAINS",
    "SearchSpace",
    "controller_parameters",
    "default_space",
    "flr_space",
    "footprint_parameters",
    "space_from_toml",
    "with_footprint",
]

#: Default box of every parameter (docs/method.md §5).
DEFAULT_BOUNDS: dict[str, tuple[float, float]] = {
    "kp1": (0.0, 150.0),
    "kd1": (0.0, 30.0),
    "kp2": (0.0, 150.0),
    "kd2": (0.0, 30.0),
    **{
        f"flr{i}_{g}_{side}": box
        for i in (1, 2)
        for g, lo_box, hi_box in (
            ("kp", (0.1, 20.0), (-20.0, -0.1)),
            ("kd", (0.1, 5.0), (-5.0, -0.1)),
        )
        for side, box in (("l", lo_box), ("u", hi_box))
    },
    "kp": (0.0, 150.0),
    "kd": (0.0, 30.0),
    **{f"flr{i}_blur{sfx}": (0.0, 0.6) for i in (1, 2) for sfx in ("", "_e", "_de")},
    **{f"flr{i}_height{sfx}": (0.4, 1.0) for i in (1, 2) for sfx in ("", "_e", "_de")},
}

#: The cascaded-PD gains that stage 2 and the ablations fix to stage 1's result.
STAGE1_GAINS: tuple[str, ...] = ("kp1", "kd1", "kp2", "kd2")


def controller_parameters(controller: str) -> tuple[str, ...]:
    """The parameter names a controller uses, in its family's packed order.

    The paper's controllers: :data:`GAIN_FIELDS` names; another family (the classical
    baselines): all its ``param_names``.

    Examples
    --------
    >>> controller_parameters("fuzzy-pd")
    ('kp1', 'kd1', 'kp2', 'kd2', 'flr1_kp_l', 'flr1_kp_u', 'flr1_kd_l', 'flr1_kd_u')
    >>> controller_parameters("feedback-linearization")
    ('omega1', 'zeta1', 'omega2', 'zeta2')
    """
    family = controller_family(controller)
    if family is CASCADE:
        return ControllerSpec.flat_fields(controller)
    return tuple(family.param_names)


def footprint_parameters(controller: str) -> tuple[str, ...]:
    """The footprint names an interval type-2 version of ``controller`` may set (empty without FLRs).

    Per used regulator: ``flrN_it2``, ``flrN_blur_e``, ``flrN_blur_de``, ``flrN_height_e``,
    ``flrN_height_de`` and the shared ``flrN_blur``, ``flrN_height``.

    Examples
    --------
    >>> footprint_parameters("pd-fuzzy")
    ('flr2_it2', 'flr2_blur_e', 'flr2_blur_de', 'flr2_height_e', 'flr2_height_de', 'flr2_blur', 'flr2_height')
    """
    family = controller_family(controller)
    if family is not CASCADE:
        return ()
    out: list[str] = []
    for f, used in zip(("flr1", "flr2"), USES_FLR[controller], strict=True):
        if used:
            out += [n for n in CASCADE_PARAMS[len(GAIN_FIELDS):] if n.startswith(f + "_")]
            out += [n for n in FOU_SHARED if n.startswith(f + "_")]
    return tuple(out)


def _expand_shared(values: Mapping[str, Any]) -> dict[str, Any]:
    """``flrN_blur`` / ``flrN_height`` replaced by their two per-input names."""
    out = {k: v for k, v in values.items() if k not in FOU_SHARED}
    for k, pair in FOU_SHARED.items():
        if k in values:
            for n in pair:
                out[n] = values[k]
    return out


def _family(controller: str) -> ControllerFamily:
    return controller_family(controller)


def _ordered(names: Sequence[str] | Mapping[str, Any], order: Sequence[str] = GAIN_FIELDS) -> list[str]:
    return [n for n in order if n in names]


@dataclass(frozen=True)
class SearchSpace:
    """A controller's search box.

    Parameters
    ----------
    controller : str
        A registered controller (:func:`flexjoint.families.controller_names`).
    bounds : mapping of str to (float, float)
        Free parameters and their ``(lower, upper)`` bounds, ``lower < upper``, finite.
    fixed : mapping of str to float, optional
        Parameters held at a value (e.g. stage 1's gains during stage 2).

    Raises
    ------
    ConfigError
        If a name is not a gain of the controller, a gain is missing, a name is both
        free and fixed, a bound pair is not ``lower < upper``, or nothing is free.

    Notes
    -----
    Free parameters are kept in the family's packed order (:data:`GAIN_FIELDS` for the
    paper's controllers) whatever order they are given in; tuners see them in that order.
    """

    controller: str
    bounds: Mapping[str, tuple[float, float]]
    fixed: Mapping[str, float] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not isinstance(self.bounds, Mapping) or not isinstance(self.fixed, Mapping):
            raise ConfigError("search space bounds and fixed values must be mappings of names")
        order = self._order
        used = controller_parameters(self.controller) + (footprint_parameters(self.controller) if self.is_it2 else ())
        for where, names in (("bounds", self.bounds), ("fixed parameters", self.fixed)):
            unknown = [n for n in names if n not in order]
            if unknown:
                raise ConfigError(
                    f"unknown parameter(s) {', '.join(map(repr, unknown))} in search-space {where}; "
                    f"names are gain names such as {', '.join(used)}"
                )
            unused = [n for n in names if n not in used]
            if unused:
                raise ConfigError(
                    f"parameter(s) {', '.join(map(repr, unused))} are not used by controller "
                    f"{self.controller!r}; it uses {', '.join(used)}"
                )
        both = [n for n in self.bounds if n in self.fixed]
        if both:
            raise ConfigError(f"parameter(s) {', '.join(map(repr, both))} are both free and fixed")
        missing = [n for n in controller_parameters(self.controller) if n not in self.bounds and n not in self.fixed]
        if missing:
            raise ConfigError(
                f"controller {self.controller!r} needs bounds or fixed values for {', '.join(missing)}"
            )
        if not self.bounds:
            raise ConfigError("the search space has no free parameter; leave at least one unfixed")
        if self.is_it2:
            self._check_footprint()
        bounds: dict[str, tuple[float, float]] = {}
        for n in _ordered(self.bounds, order):
            pair = self.bounds[n]
            if not isinstance(pair, (list, tuple, np.ndarray)) or len(pair) != 2:
                raise ConfigError(f"bounds of {n} must be a pair [lower, upper], got {pair!r}")
            lo = as_real(f"lower bound of {n}", pair[0])
            hi = as_real(f"upper bound of {n}", pair[1])
            if not lo < hi:
                raise ConfigError(
                    f"bounds of {n} must have lower < upper, got [{lo}, {hi}]; "
                    "to hold a parameter at one value, fix it instead"
                )
            bounds[n] = (lo, hi)
        fixed = {n: as_real(f"fixed value of {n}", self.fixed[n]) for n in _ordered(self.fixed, order)}
        object.__setattr__(self, "bounds", bounds)
        object.__setattr__(self, "fixed", fixed)
        if self.is_it2:
            self._check_footprint_ranges()

    def _check_footprint(self) -> None:
        """Every used regulator of an IT2 space: a fixed type code 1 or 2, its blur and height determined."""
        names = {**self.bounds, **self.fixed}
        for f, used in zip(("flr1", "flr2"), USES_FLR[self.controller], strict=True):
            if not used:
                continue
            code = f"{f}_it2"
            if code in self.bounds:
                raise ConfigError(f"{code} (the type reduction) is not tuned; fix it to 1 (km) or 2 (nt)")
            if code not in self.fixed or self.fixed[code] not in (1.0, 2.0):
                raise ConfigError(f"an interval type-2 search space fixes {code} to 1 (km) or 2 (nt)")
            for what in ("blur", "height"):
                shared = f"{f}_{what}"
                pair = FOU_SHARED[shared]
                given = [n for n in pair if n in names]
                if shared in names and given:
                    raise ConfigError(f"give {shared} or {', '.join(pair)} in a search space, not both")
                if shared not in names and len(given) != 2:
                    raise ConfigError(f"an interval type-2 search space needs bounds or a value of {shared} "
                                      f"(or of both {', '.join(pair)})")

    def _check_footprint_ranges(self) -> None:
        """Footprint boxes and values inside the valid ranges: blur in [0, 1), height in (0, 1]."""
        from ..fuzzy_it2 import check_blur, check_height

        for n in self.bounds:
            if "_blur" in n or "_height" in n:
                check = check_blur if "_blur" in n else check_height
                lo, hi = self.bounds[n]
                check(f"lower bound of {n}", lo)
                check(f"upper bound of {n}", hi)
        for n, v in self.fixed.items():
            if "_blur" in n:
                check_blur(n, v)
            elif "_height" in n:
                check_height(n, v)

    # ----------------------------------------------------------------- views
    @property
    def is_it2(self) -> bool:
        """Whether the space sets interval type-2 footprints (names from :func:`footprint_parameters`)."""
        if controller_family(self.controller) is not CASCADE:
            return False
        extra = set(CASCADE_PARAMS[len(GAIN_FIELDS):]) | set(FOU_SHARED)
        return any(n in extra for n in (*self.bounds, *self.fixed))

    @property
    def _order(self) -> tuple[str, ...]:
        """Order of the names a space may hold: the packed names, then the shared footprint names."""
        return self.parameter_names + (tuple(FOU_SHARED) if self.is_it2 else ())

    @property
    def family(self) -> ControllerFamily:
        """The controller's family (:class:`flexjoint.families.ControllerFamily`)."""
        return _family(self.controller)

    @property
    def parameter_names(self) -> tuple[str, ...]:
        """The family's packed parameter names: the columns of :meth:`gains_array`.

        :data:`GAIN_FIELDS` for the paper's controllers (:data:`CASCADE_PARAMS` for an
        interval type-2 space), the family's ``param_names`` otherwise.
        """
        if self.is_it2:
            return CASCADE_PARAMS
        return tuple(self.family.param_names)

    def columns(self, name: str) -> tuple[int, ...]:
        """The :attr:`parameter_names` columns parameter ``name`` sets (two for ``flr1_blur`` …)."""
        order = self.parameter_names
        return tuple(order.index(n) for n in FOU_SHARED.get(name, (name,)))

    @property
    def names(self) -> tuple[str, ...]:
        """Free parameter names, in the family's packed order (:data:`GAIN_FIELDS` for the paper's)."""
        return tuple(self.bounds)

    @property
    def dim(self) -> int:
        """Number of free parameters."""
        return len(self.bounds)

    @property
    def lower(self) -> NDArray[np.float64]:
        """Lower bounds of the free parameters, shape ``(dim,)``."""
        return np.array([b[0] for b in self.bounds.values()], dtype=np.float64)

    @property
    def upper(self) -> NDArray[np.float64]:
        """Upper bounds of the free parameters, shape ``(dim,)``."""
        return np.array([b[1] for b in self.bounds.values()], dtype=np.float64)

    # ------------------------------------------------------------ conversion
    def check_params(self, params: Mapping[str, float]) -> dict[str, float]:
        """Validate a free-parameter dict (exact names, finite values); return it as floats."""
        if set(params) != set(self.bounds):
            extra = sorted(set(params) - set(self.bounds))
            missing = sorted(set(self.bounds) - set(params))
            raise ConfigError(
                "parameters do not match the search space"
                + (f"; unexpected {', '.join(extra)}" if extra else "")
                + (f"; missing {', '.join(missing)}" if missing else "")
            )
        return {n: as_real(f"parameter {n}", params[n]) for n in self.bounds}

    def contains(self, params: Mapping[str, float]) -> bool:
        """Whether ``params`` lies inside the box (bounds included)."""
        p = self.check_params(params)
        return all(lo <= p[n] <= hi for n, (lo, hi) in self.bounds.items())

    def to_vector(self, params: Mapping[str, float]) -> NDArray[np.float64]:
        """Free parameters as a vector in :attr:`names` order."""
        p = self.check_params(params)
        return np.array([p[n] for n in self.bounds], dtype=np.float64)

    def from_vector(self, x: Sequence[float] | NDArray[np.float64]) -> dict[str, float]:
        """A free-parameter dict from a vector in :attr:`names` order."""
        vals = np.asarray(x, dtype=np.float64).reshape(-1)
        if vals.size != self.dim:
            raise ConfigError(f"expected {self.dim} parameter values, got {vals.size}")
        return {n: float(v) for n, v in zip(self.bounds, vals, strict=True)}

    def full(self, params: Mapping[str, float]) -> dict[str, float]:
        """Free and fixed parameters together, in the family's packed order.

        Shared footprint names (``flr1_blur``) come out as their two per-input columns.
        """
        merged = _expand_shared({**self.fixed, **self.check_params(params)})
        return {n: merged[n] for n in _ordered(merged, self.parameter_names)}

    def spec(self, params: Mapping[str, float]) -> Any:
        """The controller object of a parameter set.

        A :class:`~flexjoint.controllers.ControllerSpec` for the paper's controllers, the
        family's spec otherwise (e.g. :class:`flexjoint.baselines.LQRSpec`).
        """
        family = self.family
        if family is CASCADE:
            return ControllerSpec.from_flat(self.controller, self.full(params))
        if family.unpack is None:
            raise ConfigError(f"controller family {family.name!r} cannot build its controller objects")
        return family.unpack(self.controller, self.gains_array([params])[0])

    def gains_array(self, params_list: Sequence[Mapping[str, float]]) -> NDArray[np.float64]:
        """Packed kernel parameters, shape ``(B, P)`` in :attr:`parameter_names` order, unused slots 0.

        ``P = 14`` (:data:`GAIN_FIELDS`) for the paper's controllers, 24 (:data:`CASCADE_PARAMS`)
        for an interval type-2 space.
        """
        order = self.parameter_names
        out = np.zeros((len(params_list), len(order)), dtype=np.float64)
        if self.is_it2:  # footprint columns of an unused regulator: the type-1 values
            for n, v in FOU_TYPE1.items():
                out[:, order.index(n)] = v
        index = {n: i for i, n in enumerate(order)}
        for b, params in enumerate(params_list):
            for n, v in self.full(params).items():
                out[b, index[n]] = v
        return out

    # ------------------------------------------------------------- variants
    def fix(self, values: Mapping[str, float] | Any) -> SearchSpace:
        """A copy with ``values`` moved from the free to the fixed parameters.

        A controller object (:class:`ControllerSpec`, a baseline spec: anything with
        ``flat()``) contributes only the parameters this space's controller uses.
        """
        allowed = controller_parameters(self.controller) + footprint_parameters(self.controller)
        if not isinstance(values, Mapping) and callable(getattr(values, "flat", None)):
            vals = {k: v for k, v in values.flat().items() if k in allowed}
        else:
            vals = dict(values)
        check_keys("fixed parameters", vals, allowed)
        freed = set(vals) | {n for k in vals if k in FOU_SHARED for n in FOU_SHARED[k]}
        freed |= {k for k, pair in FOU_SHARED.items() if any(n in vals for n in pair)}
        bounds = {n: b for n, b in self.bounds.items() if n not in freed}
        fixed = {n: v for n, v in self.fixed.items() if n not in freed}
        return SearchSpace(self.controller, bounds, {**fixed, **vals})

    def with_bounds(self, bounds: Mapping[str, tuple[float, float]]) -> SearchSpace:
        """A copy with some bounds replaced (names may also be freed from :attr:`fixed`)."""
        given = dict(bounds)
        freed = set(given) | {n for k in given if k in FOU_SHARED for n in FOU_SHARED[k]}
        freed |= {k for k, pair in FOU_SHARED.items() if any(n in given for n in pair)}
        new = {**{n: b for n, b in self.bounds.items() if n not in freed}, **given}
        fixed = {n: v for n, v in self.fixed.items() if n not in freed}
        return SearchSpace(self.controller, new, fixed)

    # -------------------------------------------------------- serialization
    def to_dict(self) -> dict[str, Any]:
        """``{"controller", "bounds": {name: [lo, hi]}, "fixed": {name: value}}``."""
        return {
            "controller": self.controller,
            "bounds": {n: [lo, hi] for n, (lo, hi) in self.bounds.items()},
            "fixed": dict(self.fixed),
        }

    def to_json(self) -> str:
        """Canonical JSON of :meth:`to_dict` (what a study stores and compares)."""
        return json.dumps(self.to_dict(), sort_keys=True, allow_nan=False)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> SearchSpace:
        """Inverse of :meth:`to_dict`; unknown keys are an error."""
        check_keys("search space", data, ("controller", "bounds", "fixed"))
        if "controller" not in data or "bounds" not in data:
            raise ConfigError("a search space needs 'controller' and 'bounds'")
        bounds = data["bounds"]
        if not isinstance(bounds, Mapping):
            raise ConfigError("search space 'bounds' must be a table of name = [lower, upper]")
        return cls(
            str(data["controller"]),
            {str(k): (v[0], v[1]) if isinstance(v, (list, tuple)) and len(v) == 2 else v
             for k, v in bounds.items()},
            dict(data.get("fixed", {})),
        )

    @classmethod
    def from_toml(cls, path: str | Path, controller: str) -> SearchSpace:
        """Read a space file: ``[bounds] name = [lo, hi]`` and optional ``[fixed] name = v``.

        Parameters not named in the file keep their :func:`default_space` box; a name
        in ``[fixed]`` is removed from the free parameters. A name in both tables is a
        :class:`~flexjoint.errors.ConfigError`. :func:`space_from_toml` applies a file to
        another base space (an interval type-2 one).
        """
        return space_from_toml(path, default_space(controller))

    def summary(self) -> str:
        """One line per parameter."""
        rows = [f"search space of {self.controller} ({self.dim} free)"]
        rows += [f"  {n:<10} [{lo:g}, {hi:g}]" for n, (lo, hi) in self.bounds.items()]
        rows += [f"  {n:<10} = {v:g} (fixed)" for n, v in self.fixed.items()]
        return "\n".join(rows)


def default_space(
    controller: str,
    *,
    fixed: Mapping[str, float] | Any | None = None,
    bounds: Mapping[str, tuple[float, float]] | None = None,
) -> SearchSpace:
    """The default box of every parameter ``controller`` uses.

    Parameters
    ----------
    controller : str
        Controller name.
    fixed : mapping or controller object, optional
        Values to hold fixed (a spec contributes only the gains the controller uses).
    bounds : mapping, optional
        Boxes that replace the defaults.

    Notes
    -----
    The paper's controllers: the docs/method.md §5 boxes (:data:`DEFAULT_BOUNDS`); for the fuzzy
    variants this is the joint space of the four PD gains and the FLR bounds; the paper's
    protocol fixes the gains first (:func:`flr_space`). Another family (the classical
    baselines): its ``search_bounds``, with its ``search_fixed`` parameters held (the
    LQR's input weight ``log10_r = 0``: only the ratio ``Q/R`` matters).

    Examples
    --------
    >>> s = default_space("lqr")
    >>> s.names, s.fixed
    (('log10_q1', 'log10_q2', 'log10_q3', 'log10_q4'), {'log10_r': 0.0})
    """
    family = controller_family(controller)
    if not family.param_names:
        raise ConfigError(f"{controller} has no parameters to tune (a trained policy's weights are learned, "
                          "not searched: docs/env.md)")
    if family is not CASCADE:
        space = SearchSpace(controller, dict(family.search_bounds), dict(family.search_fixed))
        if bounds:
            space = space.with_bounds(bounds)
        if fixed is not None:
            space = space.fix(fixed)
        return space
    names = controller_parameters(controller)
    space = SearchSpace(controller, {n: DEFAULT_BOUNDS[n] for n in names})
    if bounds:
        space = space.with_bounds(bounds)
    if fixed is not None:
        space = space.fix(fixed)
    return space


def flr_space(
    controller: str,
    gains: Mapping[str, float] | ControllerSpec,
    *,
    bounds: Mapping[str, tuple[float, float]] | None = None,
) -> SearchSpace:
    """Stage 2 / ablation space: the FLR bounds free, ``kp1, kd1, kp2, kd2`` fixed.

    Parameters
    ----------
    controller : {"fuzzy-fuzzy", "fuzzy-pd", "pd-fuzzy"}
        Fuzzy variant (8, 4 and 4 free bounds).
    gains : mapping or ControllerSpec
        Stage 1's gains; only ``kp1, kd1, kp2, kd2`` are read.
    bounds : mapping, optional
        Boxes that replace the defaults.
    """
    if controller not in ("fuzzy-fuzzy", "fuzzy-pd", "pd-fuzzy"):
        raise ConfigError(f"flr_space needs a fuzzy variant, got {controller!r}")
    flat = gains.flat() if isinstance(gains, ControllerSpec) else dict(gains)
    missing = [n for n in STAGE1_GAINS if n not in flat]
    if missing:
        raise ConfigError(f"stage-1 gains are missing {', '.join(missing)}")
    vals = {n: as_real(f"stage-1 gain {n}", flat[n]) for n in STAGE1_GAINS}
    return default_space(controller, bounds=bounds, fixed=vals)


def with_footprint(
    space: SearchSpace,
    type_reduction: str = "km",
    *,
    blur: float | None = None,
    height: float | None = None,
    bounds: Mapping[str, tuple[float, float]] | None = None,
) -> SearchSpace:
    """The interval type-2 version of a fuzzy controller's space: the footprint added.

    Every regulator the controller uses gets its type code ``flrN_it2`` fixed (1: ``km``,
    2: ``nt``) and one blur ``flrN_blur`` and one lower height ``flrN_height`` (shared by
    its two inputs): free over their default boxes (:data:`DEFAULT_BOUNDS`, which contain
    the type-1 corner ``β = 0, h = 1``), or fixed when ``blur`` / ``height`` is given. The
    rest of ``space`` (stage 1's fixed gains, the FLR bounds' boxes) is kept.

    Parameters
    ----------
    space : SearchSpace
        A space of ``fuzzy-fuzzy``, ``fuzzy-pd`` or ``pd-fuzzy``.
    type_reduction : {"km", "nt"}
    blur, height : float, optional
        Hold ``β`` (in ``[0, 1)``) or ``h`` (in ``(0, 1]``) at this value for every regulator.
    bounds : mapping, optional
        Boxes replacing the footprint defaults (``flr1_blur``, …).

    Examples
    --------
    >>> s = with_footprint(flr_space("pd-fuzzy", {"kp1": 52.19, "kd1": 10.18, "kp2": 144.5, "kd2": 8.636}), "nt")
    >>> s.names, s.fixed["flr2_it2"]
    (('flr2_kp_l', 'flr2_kp_u', 'flr2_kd_l', 'flr2_kd_u', 'flr2_blur', 'flr2_height'), 2.0)
    """
    from ..fuzzy_it2 import Footprint, check_blur, check_height

    regs = [f for f, used in zip(("flr1", "flr2"), USES_FLR.get(space.controller, (False, False)), strict=True)
            if used]
    if controller_family(space.controller) is not CASCADE or not regs:
        raise ConfigError(f"interval type-2 regulators need a fuzzy controller (fuzzy-fuzzy, fuzzy-pd, pd-fuzzy), "
                          f"not {space.controller!r}")
    code = it2_code(Footprint(type_reduction=type_reduction))
    new_bounds: dict[str, tuple[float, float]] = {}
    fixed: dict[str, float] = {}
    for f in regs:
        fixed[f"{f}_it2"] = code
        for what, value, check in (("blur", blur, check_blur), ("height", height, check_height)):
            name = f"{f}_{what}"
            if value is None:
                new_bounds[name] = (bounds or {}).get(name, DEFAULT_BOUNDS[name])
            else:
                fixed[name] = check(what, value)
    drop = set(footprint_parameters(space.controller))
    return SearchSpace(
        space.controller,
        {**{n: b for n, b in space.bounds.items() if n not in drop}, **new_bounds},
        {**{n: v for n, v in space.fixed.items() if n not in drop}, **fixed},
    )


def space_from_toml(path: str | Path, base: SearchSpace) -> SearchSpace:
    """A space file (``[bounds]``, ``[fixed]``; see :meth:`SearchSpace.from_toml`) applied to ``base``.

    ``tune --flr-type it2 --space FILE`` reads its file onto the interval type-2 space of
    :func:`with_footprint`.
    """
    p = Path(path)
    try:
        data = tomllib.loads(p.read_text("utf-8"))
    except FileNotFoundError:
        raise ConfigError(f"search-space file {str(p)!r} not found") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"cannot read search-space file {str(p)!r}: {exc}") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"search-space file {str(p)!r} is not valid TOML: {exc}") from None
    check_keys(f"search-space file {str(p)!r}", data, ("bounds", "fixed"))
    bounds = data.get("bounds", {})
    fixed = data.get("fixed", {})
    if not isinstance(bounds, Mapping) or not isinstance(fixed, Mapping):
        raise ConfigError(f"search-space file {str(p)!r}: [bounds] and [fixed] must be tables")
    both = [n for n in bounds if n in fixed]
    if both:
        raise ConfigError(
            f"search-space file {str(p)!r}: {', '.join(map(repr, both))} "
            f"{'is' if len(both) == 1 else 'are'} in both [bounds] and [fixed]; a parameter is either "
            "free (give its [bounds]) or fixed (give its [fixed] value), so remove it from one table"
        )
    space = base.with_bounds(bounds) if bounds else base
    return space.fix(fixed) if fixed else space
