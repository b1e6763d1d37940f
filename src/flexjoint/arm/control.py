"""The paper's cascaded (fuzzy) PD, one cascade per joint, for the n-link arm.

Per joint ``i`` (``docs/arm.md``, "The cascade"):

    e1 = q_d − q,   e2 = q̇_d − q̇
    v_i  = (kp1_i + Δkp1_i) e1_i + (kd1_i + Δkd1_i) e2_i           (sub-plant 1: links)
    τ_d  = D̂(q) v + Ĉ(q, q̇) q̇ + ĝ(q)                              (through the model)
    θ_d  = q + K̂⁻¹ τ_d                                            (motor-angle references)
    e3 = θ_d − θ,   e4 = −θ̇                                        (θ̇_d = 0, the paper's x3d' = 0)
    u_i  = (kp2_i + Δkp2_i) e3_i + (kd2_i + Δkd2_i) e4_i + τ_d,i    (sub-plant 2: motors)

with ``D̂, Ĉ, ĝ, K̂`` those of the controller's *model* (an :class:`ArmParams` that may
differ from the plant). For ``n = 1`` this is the paper's law
(:func:`flexjoint.controllers.control_law`) operation for operation. The fuzzy regulators
are :func:`flexjoint.fuzzy.flr_scalar`, one FLR1 and one FLR2 per joint.

Packed gains (:meth:`ArmGains.to_array`): ``n`` blocks of :data:`JOINT_GAIN_FIELDS`
(``kp1, kd1, kp2, kd2`` and the 8 FLR bounds), joint-major: gain ``f`` of joint ``i``
(0-based) at ``i * N_JOINT_GAINS + JOINT_GAIN_FIELDS.index(f)``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from importlib import resources
from pathlib import Path
from typing import Any

import numba
import numpy as np
import tomllib
from numpy.typing import ArrayLike, NDArray

from .._validate import as_real, check_keys, read_toml_file
from ..controllers import CONTROLLERS, GAIN_FIELDS, USES_FLR, ControllerSpec, FLRBounds, fuzzy_domain_array
from ..errors import ConfigError, ParameterError
from ..fuzzy import DE_DOMAIN, E_DOMAIN, flr_scalar
from ..integrators import rebind
from .dynamics import (
    _WC,
    _WG,
    _WV,
    arm_model_terms,
    arm_model_terms_1,
    arm_model_terms_2,
    arm_model_terms_n,
    arm_work_size,
)
from .params import ARM_PRESETS, ArmParams, K

__all__ = [
    "ARM_CONTROLLERS",
    "ARM_REFERENCE_COLUMNS",
    "ARM_SIGNALS",
    "JOINT_GAIN_FIELDS",
    "N_JOINT_GAINS",
    "ArmControlOutput",
    "ArmGains",
    "arm_cascade_law",
    "arm_cascade_law_1",
    "arm_cascade_law_2",
    "arm_cascade_law_for",
    "arm_cascade_law_n",
    "arm_control",
    "arm_controller_mode",
    "arm_gain_names",
    "load_arm_gains",
    "reference_array",
]

#: Controllers defined for the arm: the cascaded variants. Their kernel mode numbers are
#: their indices in :data:`flexjoint.controllers.CONTROLLERS` (pd-pd 1 … pd-fuzzy 4).
ARM_CONTROLLERS: tuple[str, ...] = tuple(c for c in CONTROLLERS if c != "single-pd")
#: Per-joint gains, in packed order: the cascade's fields of
#: :data:`flexjoint.controllers.GAIN_FIELDS` (all but the single PD's ``kp, kd``).
JOINT_GAIN_FIELDS: tuple[str, ...] = tuple(
    f for f in GAIN_FIELDS if f not in ControllerSpec.required_fields("single-pd")
)
N_JOINT_GAINS = len(JOINT_GAIN_FIELDS)
#: Per-joint outputs of :func:`arm_cascade_law` besides ``u`` (columns of ``sig``).
ARM_SIGNALS: tuple[str, ...] = ("theta_d", "dkp1", "dkd1", "dkp2", "dkd2")
#: Columns of the reference array ``r`` (one row per joint): ``q_d`` and its derivatives.
#: The cascade reads the first two; the rest serve laws that need them.
ARM_REFERENCE_COLUMNS: tuple[str, ...] = ("q_d", "q_d_dot", "q_d_ddot", "q_d_dddot", "q_d_ddddot")

_KP1, _KD1, _KP2, _KD2 = (JOINT_GAIN_FIELDS.index(f) for f in ("kp1", "kd1", "kp2", "kd2"))
_FLR1 = JOINT_GAIN_FIELDS.index("flr1_kp_l")  # flr1_kp_l, flr1_kp_u, flr1_kd_l, flr1_kd_u follow
_FLR2 = JOINT_GAIN_FIELDS.index("flr2_kp_l")
#: ``_USES[mode] = (FLR1 used, FLR2 used)`` for every kernel mode (compiled constant).
_USES = np.array([USES_FLR[c] for c in CONTROLLERS], dtype=np.bool_)
_USES.setflags(write=False)
_BASE = ("kp1", "kd1", "kp2", "kd2")


def arm_controller_mode(name: str) -> int:
    """Kernel mode number of an arm controller (its index in ``CONTROLLERS``).

    Raises
    ------
    ConfigError
        If ``name`` is not one of :data:`ARM_CONTROLLERS`.
    """
    if name not in ARM_CONTROLLERS:
        raise ConfigError(f"unknown arm controller {name!r}; choose one of {', '.join(ARM_CONTROLLERS)}")
    return CONTROLLERS.index(name)


def arm_gain_names(n: int) -> tuple[str, ...]:
    """Names of the packed gain vector of an ``n``-joint arm: ``kp1_j1, kd1_j1, …, flr2_kd_u_jn``.

    Examples
    --------
    >>> arm_gain_names(2)[:5], arm_gain_names(2)[12]
    (('kp1_j1', 'kd1_j1', 'kp2_j1', 'kd2_j1', 'flr1_kp_l_j1'), 'kp1_j2')
    """
    return tuple(f"{f}_j{i + 1}" for i in range(n) for f in JOINT_GAIN_FIELDS)


# --------------------------------------------------------------------------- compiled law


def _cascade_law(
    variant: int, xm: NDArray[np.float64], r: NDArray[np.float64], params: NDArray[np.float64],
    model: NDArray[np.float64], dom: NDArray[np.float64], work: NDArray[np.float64],
    u: NDArray[np.float64], sig: NDArray[np.float64],
) -> None:  # pragma: no cover - compiled
    """The cascaded (fuzzy) PD per joint at one control instant, compiled; allocates nothing.

    Compiled as :func:`arm_cascade_law` (model terms dispatched on ``n``) and as
    ``arm_cascade_law_1``, ``arm_cascade_law_2``, ``arm_cascade_law_n`` (model terms bound
    at compile time; :func:`arm_cascade_law_for`), all from this one source.

    Parameters
    ----------
    variant : int
        Kernel mode: index in :data:`flexjoint.controllers.CONTROLLERS` of one of
        :data:`ARM_CONTROLLERS` (1 pd-pd, 2 fuzzy-fuzzy, 3 fuzzy-pd, 4 pd-fuzzy).
    xm : ndarray, shape (4n,)
        Measured state ``[q, q̇, θ, θ̇]``.
    r : ndarray, shape (n, 5)
        Per joint ``[q_d, q̇_d, q̈_d, q⃛_d, q_d⁗]`` (:data:`ARM_REFERENCE_COLUMNS`); the
        cascade reads columns 0 and 1.
    params : ndarray, shape (12 n,)
        Packed gains, joint-major blocks of :data:`JOINT_GAIN_FIELDS`.
    model : ndarray, shape (2 + 7n,)
        The controller's packed :class:`~flexjoint.arm.params.ArmParams` (``n = model[0]``).
    dom : ndarray, shape (4,)
        FLR input domains ``[e_lo, e_hi, de_lo, de_hi]``.
    work : ndarray, shape (n² + 6n,)
        Scratch (:func:`flexjoint.arm.dynamics.arm_work_size`).
    u : ndarray, shape (n,)
        Output: motor torques, N·m.
    sig : ndarray, shape (n, 5)
        Output per joint: :data:`ARM_SIGNALS` ``(θ_d, Δkp1, Δkd1, Δkp2, Δkd2)``; the Δk of an
        unused regulator is 0.
    """
    n = int(model[0])
    use1 = _USES[variant, 0]
    use2 = _USES[variant, 1]
    arm_model_terms(xm, model, work)
    nn = n * n
    ov = nn + _WV * n
    for i in range(n):
        b = i * N_JOINT_GAINS
        e1 = r[i, 0] - xm[i]
        e2 = r[i, 1] - xm[n + i]
        dkp1 = 0.0
        dkd1 = 0.0
        if use1:
            dkp1, dkd1 = flr_scalar(e1, e2, dom[0], dom[1], dom[2], dom[3], params[b + _FLR1],
                                    params[b + _FLR1 + 1], params[b + _FLR1 + 2], params[b + _FLR1 + 3])
        work[ov + i] = (params[b + _KP1] + dkp1) * e1 + (params[b + _KD1] + dkd1) * e2
        sig[i, 1] = dkp1
        sig[i, 2] = dkd1
    oc = nn + _WC * n
    og = nn + _WG * n
    ok = 2 + K * n
    for i in range(n):
        b = i * N_JOINT_GAINS
        dv = 0.0
        for k in range(n):
            dv += work[i * n + k] * work[ov + k]
        bias = work[og + i] + work[oc + i]  # g_i + (C q̇)_i
        kk = model[ok + i]
        theta_d = dv / kk + xm[i] + bias / kk
        e3 = theta_d - xm[2 * n + i]
        e4 = -xm[3 * n + i]
        dkp2 = 0.0
        dkd2 = 0.0
        if use2:
            dkp2, dkd2 = flr_scalar(e3, e4, dom[0], dom[1], dom[2], dom[3], params[b + _FLR2],
                                    params[b + _FLR2 + 1], params[b + _FLR2 + 2], params[b + _FLR2 + 3])
        u2 = (params[b + _KP2] + dkp2) * e3 + (params[b + _KD2] + dkd2) * e4
        u[i] = u2 + dv + bias
        sig[i, 0] = theta_d
        sig[i, 3] = dkp2
        sig[i, 4] = dkd2


def _compiled(name: str, **bindings: Any) -> Any:
    return numba.njit(cache=True, nogil=True, error_model="numpy")(rebind(_cascade_law, name, **bindings))


#: The cascade, compiled; its model terms dispatch on ``n = model[0]``.
arm_cascade_law = _compiled("arm_cascade_law")
#: The cascade with the ``n = 1`` closed-form model terms (the kernel's compile-time choice for one link).
arm_cascade_law_1 = _compiled("arm_cascade_law_1", arm_model_terms=arm_model_terms_1)
#: The cascade with the ``n = 2`` closed-form model terms.
arm_cascade_law_2 = _compiled("arm_cascade_law_2", arm_model_terms=arm_model_terms_2)
#: The cascade with the general model terms (any ``n``).
arm_cascade_law_n = _compiled("arm_cascade_law_n", arm_model_terms=arm_model_terms_n)


def arm_cascade_law_for(n: int) -> Any:
    """The compiled cascade specialized for ``n`` joints (same signature as :func:`arm_cascade_law`)."""
    return {1: arm_cascade_law_1, 2: arm_cascade_law_2}.get(n, arm_cascade_law_n)


# --------------------------------------------------------------------------- gains


def _joint_values(name: str, value: Any) -> tuple[float, ...]:
    if isinstance(value, (str, bytes, Mapping)) or not isinstance(value, (Sequence, np.ndarray)):
        raise ConfigError(f"gain {name} must be an array with one value per joint, got {value!r}")
    vals = list(np.asarray(value).ravel()) if isinstance(value, np.ndarray) else list(value)
    if not vals:
        raise ConfigError(f"gain {name} is empty; give one value per joint")
    return tuple(as_real(f"gain {name}[{i + 1}]", v) for i, v in enumerate(vals))


def _flr_joints(which: str, value: Any) -> tuple[FLRBounds, ...]:
    """Per-joint FLR bounds.

    From a sequence of FLRBounds or ``{"kp": [l, u], "kd": [l, u]}`` items, or from the
    TOML table ``{"kp": [[l, u], …], "kd": [[l, u], …]}``.
    """
    if isinstance(value, Mapping):
        check_keys(f"[{which}]", value, ("kp", "kd"))
        missing = [k for k in ("kp", "kd") if k not in value]
        if missing:
            raise ConfigError(f"[{which}] is missing {', '.join(missing)}")
        kp, kd = value["kp"], value["kd"]
        if not (isinstance(kp, (list, tuple)) and isinstance(kd, (list, tuple))) or len(kp) != len(kd):
            raise ConfigError(f"[{which}] kp and kd must be lists of [l, u] pairs, one per joint, of equal length")
        items: list[Any] = [{"kp": a, "kd": b} for a, b in zip(kp, kd, strict=True)]
    elif isinstance(value, (list, tuple)):
        items = list(value)
    else:
        raise ConfigError(f"{which} must be per-joint FLRBounds or a table with kp, kd; got {type(value).__name__}")
    if not items:
        raise ConfigError(f"{which} is empty; give one pair of bounds per joint")
    out = []
    for i, item in enumerate(items):
        if isinstance(item, FLRBounds):
            out.append(item)
        elif isinstance(item, Mapping):
            where = f"[{which}] of joint {i + 1}"
            check_keys(where, item, ("kp", "kd"))
            missing = [k for k in ("kp", "kd") if k not in item]
            if missing:
                raise ConfigError(f"{where} is missing {', '.join(missing)}")
            out.append(FLRBounds(kp=item["kp"], kd=item["kd"]))
        else:
            raise ConfigError(f"{which} of joint {i + 1} must be FLRBounds or a table, got {type(item).__name__}")
    return tuple(out)


@dataclass(frozen=True)
class ArmGains:
    """A cascaded controller for the arm and its per-joint gains.

    Parameters
    ----------
    name : str
        One of :data:`ARM_CONTROLLERS`.
    kp1, kd1 : sequence of float
        Link (sub-plant 1) PD gains per joint, 1/s² and 1/s.
    kp2, kd2 : sequence of float
        Motor (sub-plant 2) PD gains per joint, N·m/rad and N·m·s/rad.
    flr1, flr2 : sequence of FLRBounds, optional
        Per-joint fuzzy-regulator bounds (required by the variants that use them;
        ignored by the others). A TOML-style table ``{"kp": [[l, u], …], "kd": […]}`` is
        accepted too.

    Examples
    --------
    >>> g = ArmGains.preset("pd-pd")
    >>> g.n, g.to_array().shape
    (2, (24,))
    """

    name: str
    kp1: tuple[float, ...]
    kd1: tuple[float, ...]
    kp2: tuple[float, ...]
    kd2: tuple[float, ...]
    flr1: tuple[FLRBounds, ...] | None = None
    flr2: tuple[FLRBounds, ...] | None = None

    def __post_init__(self) -> None:
        arm_controller_mode(self.name)
        for f in _BASE:
            object.__setattr__(self, f, _joint_values(f, getattr(self, f)))
        n = len(self.kp1)
        if any(len(getattr(self, f)) != n for f in _BASE):
            listing = ", ".join(f"{f}: {len(getattr(self, f))}" for f in _BASE)
            raise ConfigError(f"gains must have one value per joint for each of kp1, kd1, kp2, kd2; got {listing}")
        for f in ("flr1", "flr2"):
            v = getattr(self, f)
            if v is not None:
                bounds = _flr_joints(f, v)
                if len(bounds) != n:
                    raise ConfigError(f"{f} has bounds for {len(bounds)} joints, the gains for {n}")
                object.__setattr__(self, f, bounds)
        for f, used in zip(("flr1", "flr2"), USES_FLR[self.name], strict=True):
            if used and getattr(self, f) is None:
                raise ConfigError(f"controller {self.name!r} needs {f}; add its per-joint bounds to the gains")

    @property
    def n(self) -> int:
        """Number of joints."""
        return len(self.kp1)

    @property
    def mode(self) -> int:
        """Kernel mode number (index in :data:`flexjoint.controllers.CONTROLLERS`)."""
        return arm_controller_mode(self.name)

    def with_controller(self, name: str) -> ArmGains:
        """The same gains under another arm controller name (validated)."""
        return replace(self, name=name)

    def joint(self, i: int) -> ControllerSpec:
        """Joint ``i``'s (1-based) gains as a single-link :class:`ControllerSpec` of the same name."""
        if isinstance(i, bool) or not isinstance(i, (int, np.integer)) or not 1 <= i <= self.n:
            raise ParameterError(f"joint index must be an integer in 1..{self.n}, got {i!r}")
        k = i - 1
        return ControllerSpec(
            name=self.name, kp1=self.kp1[k], kd1=self.kd1[k], kp2=self.kp2[k], kd2=self.kd2[k],
            flr1=None if self.flr1 is None else self.flr1[k], flr2=None if self.flr2 is None else self.flr2[k],
        )

    def to_array(self) -> NDArray[np.float64]:
        """Pack into the kernel's layout: ``n`` joint blocks of :data:`JOINT_GAIN_FIELDS` (unused FLR slots 0)."""
        out = np.zeros(N_JOINT_GAINS * self.n, dtype=np.float64)
        for i in range(self.n):
            packed = self.joint(i + 1).to_array()  # GAIN_FIELDS order
            for f, name in enumerate(JOINT_GAIN_FIELDS):
                out[i * N_JOINT_GAINS + f] = packed[GAIN_FIELDS.index(name)]
        return out

    def flat(self) -> dict[str, float]:
        """Set gains keyed by :func:`arm_gain_names` (``kp1_j1``, …, ``flr2_kd_u_j2``)."""
        out: dict[str, float] = {}
        for i in range(self.n):
            for name, v in self.joint(i + 1).flat().items():
                out[f"{name}_j{i + 1}"] = v
        return out

    @classmethod
    def from_flat(cls, name: str, flat: Mapping[str, float], n: int) -> ArmGains:
        """Build from :func:`arm_gain_names`-keyed values (a tuner's parameter dict)."""
        names = arm_gain_names(n)
        check_keys("arm gain names", flat, names)
        joints = []
        for i in range(n):
            suffix = f"_j{i + 1}"
            sub = {k[: -len(suffix)]: v for k, v in flat.items() if k.endswith(suffix)}
            joints.append(ControllerSpec.from_flat(name, sub))
        return cls._from_joints(name, joints)

    @classmethod
    def from_packed(cls, name: str, packed: ArrayLike) -> ArmGains:
        """Inverse of :meth:`to_array` for controller ``name`` (the FLR slots it does not use are dropped).

        Raises
        ------
        ParameterError
            If ``packed`` is not ``12 n`` finite numbers.
        """
        arm_controller_mode(name)
        row = np.asarray(packed, dtype=np.float64).ravel()
        if row.size == 0 or row.size % N_JOINT_GAINS or not np.all(np.isfinite(row)):
            raise ParameterError(f"packed arm gains must be 12 n finite numbers, got {row.size} values")
        need = ControllerSpec.flat_fields(name)
        joints = []
        for i in range(row.size // N_JOINT_GAINS):
            block = dict(zip(JOINT_GAIN_FIELDS, row[i * N_JOINT_GAINS:(i + 1) * N_JOINT_GAINS].tolist(), strict=True))
            joints.append(ControllerSpec.from_flat(name, {k: block[k] for k in need}))
        return cls._from_joints(name, joints)

    @classmethod
    def _from_joints(cls, name: str, joints: Sequence[ControllerSpec]) -> ArmGains:
        kw: dict[str, Any] = {f: tuple(getattr(j, f) for j in joints) for f in _BASE}
        for f in ("flr1", "flr2"):
            vals = [getattr(j, f) for j in joints]
            kw[f] = tuple(vals) if all(v is not None for v in vals) else None
        return cls(name=name, **kw)

    def to_mapping(self) -> dict[str, Any]:
        """The gains-file layout: ``kp1 … kd2`` arrays, ``[flr1]``/``[flr2]`` with ``kp, kd`` lists of pairs."""
        out: dict[str, Any] = {f: list(getattr(self, f)) for f in _BASE}
        for f in ("flr1", "flr2"):
            b = getattr(self, f)
            if b is not None:
                out[f] = {"kp": [list(x.kp) for x in b], "kd": [list(x.kd) for x in b]}
        return out

    def to_toml(self) -> str:
        """Serialize in the arm gains-file format read by :func:`load_arm_gains`."""
        import tomli_w

        return f"# flexjoint arm gains for controller {self.name}\n" + tomli_w.dumps(self.to_mapping())

    @classmethod
    def from_mapping(cls, name: str, data: Mapping[str, Any], where: str = "arm gains") -> ArmGains:
        """Build from the gains-file layout; unknown or missing keys are a :class:`ConfigError`."""
        if not isinstance(data, Mapping):
            raise ConfigError(f"{where} must be a table, got {type(data).__name__}")
        check_keys(where, data, (*_BASE, "flr1", "flr2"))
        missing = [f for f in _BASE if f not in data]
        if missing:
            raise ConfigError(f"{where} is missing {', '.join(missing)}; give one value per joint for each")
        try:
            return cls(name=name, **dict(data))
        except (ConfigError, ParameterError) as exc:
            raise ConfigError(f"{where}: {exc}") from None

    @classmethod
    def preset(cls, name: str = "pd-pd", arm: str = "two-link") -> ArmGains:
        """Default gains of an arm preset (:data:`~flexjoint.arm.params.ARM_PRESETS`) for controller ``name``.

        ``"two-link"``: ``presets/two-link-gains.toml``, found by the grid search of
        ``benchmarks/arm_default_gains.py`` (``docs/arm.md``, "Default gains").
        """
        arm_controller_mode(name)
        if arm not in ARM_PRESETS:
            raise ConfigError(f"unknown arm preset {arm!r}; choose one of {', '.join(ARM_PRESETS)}")
        text = resources.files("flexjoint").joinpath(f"presets/{arm}-gains.toml").read_text("utf-8")
        return cls.from_mapping(name, tomllib.loads(text), where=f"preset {arm!r} gains")


def load_arm_gains(source: str | Path, name: str) -> ArmGains:
    """Read arm gains for controller ``name`` from a preset name or a TOML file.

    The file holds arrays ``kp1, kd1, kp2, kd2`` (one value per joint) and, for the fuzzy
    variants, ``[flr1]``/``[flr2]`` tables with ``kp = [[l, u], …]`` and ``kd = [[l, u], …]``.

    Raises
    ------
    ConfigError
        Missing/unreadable/invalid file, unknown or missing keys, bad values.
    """
    arm_controller_mode(name)
    if str(source) in ARM_PRESETS:
        return ArmGains.preset(name, str(source))
    path = Path(source)
    data = read_toml_file(path, "arm gains file", f"give one of {', '.join(ARM_PRESETS)} or a .toml path")
    return ArmGains.from_mapping(name, data, where=f"arm gains file {str(path)!r}")


# --------------------------------------------------------------------------- NumPy-facing


@dataclass(frozen=True, eq=False)
class ArmControlOutput:
    """One evaluation of the arm's cascade.

    Attributes
    ----------
    u : ndarray, shape (n,)
        Motor torques, N·m.
    theta_d : ndarray, shape (n,)
        Motor-angle references, rad.
    dkp1, dkd1, dkp2, dkd2 : ndarray, shape (n,)
        FLR adjustments per joint (0 where a regulator is not used).
    """

    u: NDArray[np.float64]
    theta_d: NDArray[np.float64]
    dkp1: NDArray[np.float64]
    dkd1: NDArray[np.float64]
    dkp2: NDArray[np.float64]
    dkd2: NDArray[np.float64]


def reference_array(reference: ArrayLike, n: int) -> NDArray[np.float64]:
    """Reference rows ``(n, 5)`` from ``q_d`` (shape (n,)) or ``(n, k)`` columns, ``k ≤ 5`` (rest 0)."""
    try:
        r = np.array(reference, dtype=np.float64)
    except (TypeError, ValueError):
        raise ParameterError(f"reference must be numbers, got {reference!r}") from None
    if r.ndim == 1:
        r = r[:, None]
    width = len(ARM_REFERENCE_COLUMNS)
    if r.ndim != 2 or r.shape[0] != n or not 1 <= r.shape[1] <= width:
        raise ParameterError(
            f"reference must have shape ({n},) or ({n}, k) with k <= {width}, got {np.shape(reference)}"
        )
    if not np.all(np.isfinite(r)):
        raise ParameterError("reference must be finite")
    out = np.zeros((n, width))
    out[:, : r.shape[1]] = r
    return out


def arm_control(
    x: ArrayLike,
    reference: ArrayLike,
    gains: ArmGains,
    model: ArmParams,
    e_domain: tuple[float, float] = E_DOMAIN,
    de_domain: tuple[float, float] = DE_DOMAIN,
) -> ArmControlOutput:
    """Evaluate the cascade ``gains`` at measured state ``x`` (calls :func:`arm_cascade_law`).

    Parameters
    ----------
    x : array_like, shape (4n,)
        Measured ``[q, q̇, θ, θ̇]``.
    reference : array_like, shape (n,) or (n, k)
        ``q_d`` per joint, or rows ``[q_d, q̇_d, …]`` (see :data:`ARM_REFERENCE_COLUMNS`).
    gains : ArmGains
    model : ArmParams
        The controller's model of the arm.
    e_domain, de_domain : (float, float)
        FLR input domains.

    Examples
    --------
    >>> out = arm_control([0.0] * 8, [1.0, 0.5], ArmGains.preset("pd-pd"), ArmParams.preset("two-link"))
    >>> out.u.shape
    (2,)
    """
    if not isinstance(gains, ArmGains):
        raise ConfigError(f"gains must be ArmGains, got {type(gains).__name__}")
    if not isinstance(model, ArmParams):
        raise ConfigError(f"model must be ArmParams, got {type(model).__name__}")
    n = model.n
    if gains.n != n:
        raise ParameterError(f"gains are for {gains.n} joints, the model has {n}")
    try:
        xv = np.array(x, dtype=np.float64).ravel()
    except (TypeError, ValueError):
        raise ParameterError(f"x must be {4 * n} numbers, got {x!r}") from None
    if xv.size != 4 * n:
        raise ParameterError(f"x must have {4 * n} values, got {xv.size}")
    r = reference_array(reference, n)
    u = np.empty(n)
    sig = np.empty((n, len(ARM_SIGNALS)))
    arm_cascade_law(gains.mode, xv, r, gains.to_array(), model.to_array(),
                    fuzzy_domain_array(e_domain, de_domain), np.empty(arm_work_size(n)), u, sig)
    return ArmControlOutput(u=u, theta_d=sig[:, 0].copy(), dkp1=sig[:, 1].copy(), dkd1=sig[:, 2].copy(),
                            dkp2=sig[:, 3].copy(), dkd2=sig[:, 4].copy())
