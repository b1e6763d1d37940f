"""Plant and controller families: what the batch kernel is specialized on.

The kernel has one episode loop (:mod:`flexjoint.kernel`). It is compiled once per
``(plant family, controller family, integrator)``: the family objects below carry the
compiled building blocks the loop calls, and the names of their packed parameter layouts.
Nothing else in flexjoint repeats these names.

A **plant family** (:class:`PlantFamily`) declares how a packed parameter row is laid
out, how many joints, states and disturbance inputs a row describes, and how to advance the
state over one integration step.

A **controller family** (:class:`ControllerFamily`) declares the controllers it serves
(a variant number per name), the names of its packed parameters, the per-control-step
signals it records, and its compiled law::

    law(variant, xm, r, params, model, aux, work, u, sig) -> None

with ``xm`` the measured state, ``r`` the reference (one row per joint: value and four
derivatives), ``params`` the packed controller parameters, ``model`` the controller's own
packed plant parameters (model mismatch: the plant may differ), ``aux`` per-batch constants,
``work`` scratch, ``u`` the commanded torques (output) and ``sig`` its recorded signals
(output).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

from .errors import ConfigError

__all__ = [
    "ControllerFamily",
    "ControllerObject",
    "PlantFamily",
    "controller_family",
    "controller_names",
    "pack_rows",
    "register_controller_family",
]


@runtime_checkable
class ControllerObject(Protocol):
    """What flexjoint needs of a controller object (a family's spec): its name and gains layout.

    :class:`flexjoint.controllers.ControllerSpec` and the baseline specs of
    :mod:`flexjoint.baselines` satisfy it.
    """

    name: str

    def to_mapping(self) -> dict[str, Any]:
        """The gains-file layout."""
        ...

    def to_toml(self) -> str:
        """The gains file."""
        ...


@dataclass(frozen=True, eq=False)
class PlantFamily:
    """A plant family's layout and compiled building blocks.

    Attributes
    ----------
    name : str
        Family name (``"single-link"``, ``"arm"``); names the compiled kernels.
    dims : Numba function
        ``dims(p) -> (n_joints, nx, nd)`` from a packed parameter row.
    init : Numba function
        ``init(x0) -> x``: the loop's state value from an initial-state row. The single link
        uses a tuple of four floats (kept in registers), array plants an array; both index
        as ``x[k]``.
    steps : mapping of str to Numba function
        One step function per integrator name (``euler``, ``rk4``, ``exact``):
        ``step(x, u, d, p, dt, limit, work) -> (x, diverged)`` advances the state over
        ``dt`` with ``u`` and ``d`` held (array states in place) and returns the old state
        with ``diverged`` True if the new one is non-finite or exceeds ``limit``. Each
        integrator gets its own compiled loop.
    zero_d, draw_uniform, deterministic_d : Numba functions
        The disturbance value (``zero_d(nd)``), a uniform redraw
        ``draw_uniform(sh, sl, ih, il, lo1, w1, lo2, w2, d) -> (sh, sl, d)`` (link-side
        ``-A1 + 2 A1 r``, motor-side likewise, joint by joint) and the deterministic models
        ``deterministic_d(t, dist, d) -> d``. The single link uses a pair of floats (kept in
        registers), array plants an array.
    work_size : Numba function
        ``work_size(p) -> int``: scratch floats one episode needs for ``step``.
    """

    name: str
    dims: Any
    init: Any
    steps: Mapping[str, Any]
    zero_d: Any
    draw_uniform: Any
    deterministic_d: Any
    work_size: Any


@dataclass(frozen=True, eq=False)
class ControllerFamily:
    """A controller family: its controllers, packed layout, signals and compiled law.

    Attributes
    ----------
    name : str
        Family name (names the compiled kernels).
    controllers : tuple of str
        Controller names; a controller's variant number is its index here.
    param_names : tuple of str
        Names of the packed parameter vector, in order.
    signal_names : tuple of str
        Names of the per-control-step signals the law writes into ``sig``, for one joint
        (an n-joint plant records them per joint).
    law : Numba function
        ``law(variant, xm, r, params, model, aux, work, u, sig)``.
    work_size : int
        Scratch floats per joint the law needs.
    work_size_sq : int
        Further scratch floats per joint *pair* (``n²`` of them for ``n`` joints), for a law
        that holds an ``n × n`` matrix (the arm's mass matrix). The law gets
        ``work_size n + work_size_sq n² + 1`` floats.
    cache : bool
        Whether compiled kernels of this family go to Numba's on-disk cache (False for
        laws defined at run time, such as user laws).
    pack : callable, optional
        ``pack(spec) -> ndarray`` packing a controller object of this family.
    unpack : callable, optional
        ``unpack(name, row) -> spec``, the inverse of ``pack``.
    aux : callable, optional
        ``aux(config) -> ndarray``: the per-batch constants the law reads (default: the
        fuzzy input domains ``[e_lo, e_hi, de_lo, de_hi]`` of the simulation config).
    prepare : callable, optional
        ``prepare(params, model, reference, config) -> rows``: the rows the compiled law
        reads, computed in Python before the kernel from the packed parameters
        ``params`` (1 or B rows of :attr:`param_names`), the controller's plant models
        ``model`` (1 or B packed rows), the :class:`~flexjoint.references.Reference` and
        the :class:`~flexjoint.simulate.SimConfig` (1 or B rows; e.g. the parameters
        followed by a gain designed for the model, as the LQR does). Without it the
        law reads ``params`` as they are.
    from_mapping : callable, optional
        ``from_mapping(name, data, where) -> spec``: a controller object from a gains-file
        table (unknown keys are an error); :func:`flexjoint.controllers.load_gains` reads
        families' gains files with it.
    default_spec : callable, optional
        ``default_spec(name) -> spec``: the documented default parameters (what
        ``--gains paper``/``default`` gives for a family without published gains).
    signal_units : mapping of str to str
        Unit of each of :attr:`signal_names`.
    search_bounds : mapping of str to (float, float)
        The default tuning box of the free parameters (``flexjoint.tuning.default_space``).
    search_fixed : mapping of str to float
        Parameters a default tuning space holds fixed.
    optional_params : mapping of str to float
        Trailing parameters a packed row may add after :attr:`param_names` (all of them,
        in this order), with the values that mean "off": a row holds either
        ``param_names`` or ``param_names + optional_params`` and the law reads the extra
        columns only when the row has them (the cascade's interval type-2 footprints).
        :func:`pack_rows` pads short rows with these values when a batch mixes both.
    """

    name: str
    controllers: tuple[str, ...]
    param_names: tuple[str, ...]
    signal_names: tuple[str, ...]
    law: Any
    work_size: int = 0
    work_size_sq: int = 0
    cache: bool = True
    pack: Callable[[Any], Any] | None = field(default=None, compare=False)
    unpack: Callable[[str, Any], Any] | None = field(default=None, compare=False)
    aux: Callable[[Any], Any] | None = field(default=None, compare=False)
    prepare: Callable[[Any, Any, Any, Any], Any] | None = field(default=None, compare=False)
    from_mapping: Callable[[str, Mapping[str, Any], str], Any] | None = field(default=None, compare=False)
    default_spec: Callable[[str], Any] | None = field(default=None, compare=False)
    signal_units: Mapping[str, str] = field(default_factory=dict, compare=False)
    search_bounds: Mapping[str, tuple[float, float]] = field(default_factory=dict, compare=False)
    search_fixed: Mapping[str, float] = field(default_factory=dict, compare=False)
    optional_params: Mapping[str, float] = field(default_factory=dict, compare=False)

    @property
    def row_widths(self) -> tuple[int, ...]:
        """Accepted widths of a packed row (one, or two with :attr:`optional_params`)."""
        n = len(self.param_names)
        return (n, n + len(self.optional_params)) if self.optional_params else (n,)

    def variant(self, controller: str) -> int:
        """Variant number of ``controller`` in this family."""
        try:
            return self.controllers.index(controller)
        except ValueError:
            raise ConfigError(
                f"controller {controller!r} is not in family {self.name!r} ({', '.join(self.controllers)})"
            ) from None


def pack_rows(family: ControllerFamily, specs: Any) -> Any:
    """Packed rows of controller objects of one family, shape ``(B, P)``.

    Rows of different accepted widths (:attr:`ControllerFamily.row_widths`) are padded to the
    longest with the family's :attr:`~ControllerFamily.optional_params` values.
    """
    import numpy as np

    if family.pack is None:
        raise ConfigError(f"controller family {family.name!r} cannot pack a spec")
    rows = [np.asarray(family.pack(sp), dtype=np.float64).reshape(-1) for sp in specs]
    width = max(r.shape[0] for r in rows)
    if any(r.shape[0] != width for r in rows) and family.optional_params:
        n = len(family.param_names)
        pad = np.array(list(family.optional_params.values()), dtype=np.float64)
        rows = [np.concatenate([r, pad]) if r.shape[0] == n else r for r in rows]
    return np.stack(rows)


_FAMILIES: dict[str, ControllerFamily] = {}
_BY_CONTROLLER: dict[str, ControllerFamily] = {}


def register_controller_family(family: ControllerFamily, *, replace: bool = False) -> ControllerFamily:
    """Register a controller family so that its controller names resolve (idempotent).

    With ``replace`` (user laws), a family already serving one of the names is removed
    first.

    Raises
    ------
    ConfigError
        If another family already registered one of its names (and not ``replace``).
    """
    old = _FAMILIES.get(family.name)
    if old is not None and old is not family and not replace:
        raise ConfigError(f"a controller family named {family.name!r} is already registered")
    for name in family.controllers:
        other = _BY_CONTROLLER.get(name)
        if other is not None and other.name != family.name:
            if not replace:
                raise ConfigError(f"controller {name!r} already belongs to family {other.name!r}")
            _FAMILIES.pop(other.name, None)
            for n in other.controllers:
                _BY_CONTROLLER.pop(n, None)
    _FAMILIES[family.name] = family
    for name in family.controllers:
        _BY_CONTROLLER[name] = family
    return family


def controller_family(controller: str) -> ControllerFamily:
    """The registered family serving controller name ``controller``."""
    try:
        return _BY_CONTROLLER[controller]
    except KeyError:
        raise ConfigError(
            f"unknown controller {controller!r}; choose one of {', '.join(controller_names())}"
        ) from None


def controller_names() -> tuple[str, ...]:
    """Every registered controller name, family by family in registration order."""
    return tuple(n for fam in _FAMILIES.values() for n in fam.controllers)
