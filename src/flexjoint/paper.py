"""The paper's printed numbers, and the checks that explain where flexjoint differs.

The values the paper prints (costs, step metrics, transfer function, Jacobians,
single-PD behaviour, tuning claims) are package data, ``data/paper_reported.toml``,
read by :func:`paper_reported`. Each is kept as the printed string, so its precision
(half a unit of the last printed digit, :attr:`Printed.half_unit`) is known.

The checks run flexjoint's own computations against those strings:

* :func:`transfer_function_check` — the printed ``X1/X1d`` against the symbolic
  derivation (:func:`flexjoint.analysis.transfer_function`), coefficient by coefficient,
  and a catalogue of algebra slips (:data:`TF_SLIPS`), each evaluated numerically; a
  slip is reported only when its coefficients reproduce the printed digits.
* :func:`jacobian_check` — the printed error Jacobian against
  :func:`flexjoint.analysis.paper_jacobian`: which entries differ, and which gain value
  the printed matrix and eigenvalues actually use.
* :func:`cost_ratios` — printed over reproduced cost per controller, and whether the
  printed fuzzyPD/PD ratio is the reproduced one.
* :func:`single_pd_check` — what the published single-PD gains do in the simulation,
  under each integrator, with the eigenvalues that say why.

:func:`paper_comparison` assembles the rows of ``results.json["paper_comparison"]``
(``quantity, paper, reproduced, difference, explanation``); every reproduced value is
computed here or by the function named in the row's trace (:attr:`ComparisonRow.source`).
The method and conventions are described in ``docs/method.md``.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from decimal import Decimal, InvalidOperation
from functools import lru_cache
from importlib import resources
from typing import Any

import numpy as np
import tomllib

from ._validate import check_keys
from .controllers import ControllerSpec, paper_preset
from .errors import ConfigError
from .plant import PlantParams

__all__ = [
    "CASCADES",
    "TF_SLIPS",
    "ComparisonInputs",
    "ComparisonRow",
    "CostRatios",
    "JacobianCheck",
    "PaperReported",
    "Printed",
    "SinglePDCheck",
    "SlipResult",
    "TransferFunctionCheck",
    "cost_ratios",
    "episodes_to_within",
    "jacobian_check",
    "match_order",
    "numeric_difference",
    "paper_comparison",
    "paper_reported",
    "single_pd_check",
    "transfer_function_check",
    "tuning_comparison",
    "x3_reversals",
]

#: The four cascaded variants of the paper's ablation table, in its order.
CASCADES: tuple[str, ...] = ("fuzzy-fuzzy", "pd-pd", "fuzzy-pd", "pd-fuzzy")
_PAPER_NAMES = {"fuzzy-fuzzy": "fuzzy+fuzzy", "pd-pd": "PD+PD", "fuzzy-pd": "fuzzy+PD", "pd-fuzzy": "PD+fuzzy"}


# --------------------------------------------------------------------------- printed values


@dataclass(frozen=True)
class Printed:
    """A number as the paper prints it.

    Parameters
    ----------
    text : str
        The printed digits, e.g. ``"1624.5846"`` or ``"3.9e-5"``.
    """

    text: str

    def __post_init__(self) -> None:
        try:
            d = Decimal(self.text)
        except (InvalidOperation, TypeError):
            raise ConfigError(f"printed value {self.text!r} is not a number") from None
        if not d.is_finite():
            raise ConfigError(f"printed value {self.text!r} is not finite")

    @property
    def value(self) -> float:
        """The printed number."""
        return float(Decimal(self.text))

    @property
    def half_unit(self) -> float:
        """Half a unit of the last printed decimal: the printed value's rounding interval.

        A number printed without decimals (``"100"``, ``"-815"``, ``"0"``) is read as exact
        (0): the paper prints such entries when they are exact (``k / I_l = 100``).
        """
        exponent = int(Decimal(self.text).as_tuple().exponent)
        return 0.5 * 10.0**exponent if exponent < 0 else 0.0

    def reproduced_by(self, x: float) -> bool:
        """Whether ``x`` rounds to the printed digits (within :attr:`half_unit`)."""
        return math.isfinite(x) and abs(x - self.value) <= self.half_unit * (1 + 1e-9) + 1e-12 * abs(self.value)


def _printed(where: str, v: Any) -> Printed:
    if not isinstance(v, str):
        raise ConfigError(f"{where}: printed values are strings of digits, got {v!r}")
    return Printed(v)


def _printed_list(where: str, v: Any) -> tuple[Printed, ...]:
    if not isinstance(v, list):
        raise ConfigError(f"{where}: expected a list of printed values")
    return tuple(_printed(where, x) for x in v)


def _printed_pairs(where: str, v: Any) -> tuple[tuple[Printed, Printed], ...]:
    if not isinstance(v, list) or not all(isinstance(p, list) and len(p) == 2 for p in v):
        raise ConfigError(f"{where}: expected a list of [re, im] pairs")
    return tuple((_printed(where, a), _printed(where, b)) for a, b in v)


def _printed_matrix(where: str, v: Any) -> tuple[tuple[Printed, ...], ...]:
    if not isinstance(v, list) or len(v) != 4 or not all(isinstance(r, list) and len(r) == 4 for r in v):
        raise ConfigError(f"{where}: expected a 4 x 4 matrix")
    return tuple(tuple(_printed(where, x) for x in row) for row in v)


@dataclass(frozen=True)
class PaperReported:
    """Everything the paper prints that flexjoint compares with (see ``data/paper_reported.toml``).

    Costs are stored as ``J > 0``; the paper prints ``-J`` (:attr:`cost_sign`).
    """

    costs: dict[str, Printed]
    cost_sign: int
    retuned: tuple[str, ...]
    overshoot_pct: dict[str, Printed]
    faster_settling: str
    equilibrium_error: dict[str, Printed]
    smoother_x3: str
    gain_adjustments: str
    sine_smaller_error: str
    single_pd_gains: tuple[Printed, Printed]
    single_pd_behaviour: str
    tf_num: tuple[Printed, ...]
    tf_den: tuple[Printed, ...]
    tf_poles: tuple[tuple[Printed, Printed], ...]
    jacobian: tuple[tuple[Printed, ...], ...]
    jacobian_eigs: tuple[tuple[Printed, Printed], ...]
    jacobian_worst: tuple[tuple[Printed, ...], ...]
    jacobian_worst_eigs: tuple[tuple[Printed, Printed], ...]
    episodes_per_stage: Printed
    convergence_claim: str
    better_ablation: str
    better_than: str
    future_work: tuple[str, ...] = field(default_factory=tuple)

    @classmethod
    def from_mapping(cls, data: Mapping[str, Any]) -> PaperReported:
        """Build from the TOML mapping; unknown or missing keys are a :class:`ConfigError`."""
        sections = {
            "costs": {"printed_sign", "retuned", *CASCADES},
            "step": {"overshoot_pct_fuzzy-fuzzy", "overshoot_pct_pd-pd", "faster_settling",
                     "equilibrium_error_pd-pd", "equilibrium_error_fuzzy-fuzzy", "smoother_x3",
                     "gain_adjustments"},
            "sine": {"smaller_error"},
            "single_pd": {"kp", "kd", "behaviour"},
            "transfer_function": {"num", "den", "poles"},
            "jacobian": {"matrix", "eigs"},
            "jacobian_flr_worst": {"matrix", "eigs"},
            "tuning": {"episodes_per_stage", "convergence", "better_ablation", "better_than"},
            "future_work": {"items"},
        }
        check_keys("paper_reported.toml", data, sections)
        for name, keys in sections.items():
            sec = data.get(name)
            if not isinstance(sec, Mapping):
                raise ConfigError(f"paper_reported.toml: missing section [{name}]")
            check_keys(f"paper_reported.toml [{name}]", sec, keys)
            missing = sorted(keys - set(sec))
            if missing:
                raise ConfigError(f"paper_reported.toml [{name}]: missing {', '.join(missing)}")
        c, st, sp, tf = data["costs"], data["step"], data["single_pd"], data["transfer_function"]
        j, jw, tu = data["jacobian"], data["jacobian_flr_worst"], data["tuning"]
        return cls(
            costs={n: _printed(f"costs.{n}", c[n]) for n in CASCADES},
            cost_sign=int(c["printed_sign"]),
            retuned=tuple(str(v) for v in c["retuned"]),
            overshoot_pct={n: _printed(f"step.overshoot_pct_{n}", st[f"overshoot_pct_{n}"])
                           for n in ("fuzzy-fuzzy", "pd-pd")},
            faster_settling=str(st["faster_settling"]),
            equilibrium_error={n: _printed(f"step.equilibrium_error_{n}", st[f"equilibrium_error_{n}"])
                               for n in ("fuzzy-fuzzy", "pd-pd")},
            smoother_x3=str(st["smoother_x3"]),
            gain_adjustments=str(st["gain_adjustments"]),
            sine_smaller_error=str(data["sine"]["smaller_error"]),
            single_pd_gains=(_printed("single_pd.kp", sp["kp"]), _printed("single_pd.kd", sp["kd"])),
            single_pd_behaviour=str(sp["behaviour"]),
            tf_num=_printed_list("transfer_function.num", tf["num"]),
            tf_den=_printed_list("transfer_function.den", tf["den"]),
            tf_poles=_printed_pairs("transfer_function.poles", tf["poles"]),
            jacobian=_printed_matrix("jacobian.matrix", j["matrix"]),
            jacobian_eigs=_printed_pairs("jacobian.eigs", j["eigs"]),
            jacobian_worst=_printed_matrix("jacobian_flr_worst.matrix", jw["matrix"]),
            jacobian_worst_eigs=_printed_pairs("jacobian_flr_worst.eigs", jw["eigs"]),
            episodes_per_stage=_printed("tuning.episodes_per_stage", tu["episodes_per_stage"]),
            convergence_claim=str(tu["convergence"]),
            better_ablation=str(tu["better_ablation"]),
            better_than=str(tu["better_than"]),
            future_work=tuple(str(v) for v in data["future_work"]["items"]),
        )


@lru_cache(maxsize=1)
def paper_reported() -> PaperReported:
    """The paper's printed values, read once from the package data."""
    text = resources.files("flexjoint").joinpath("data/paper_reported.toml").read_text("utf-8")
    return PaperReported.from_mapping(tomllib.loads(text))


def _values(p: Sequence[Printed]) -> list[float]:
    return [x.value for x in p]


def _complex(pairs: Sequence[tuple[Printed, Printed]]) -> list[complex]:
    return [complex(a.value, b.value) for a, b in pairs]


def _eig_key(z: complex) -> tuple[float, float]:
    return (round(z.real, 9), round(z.imag, 9))


def _eigs_match(computed: Sequence[complex], printed: Sequence[tuple[Printed, Printed]]) -> bool:
    """Whether every printed eigenvalue is reproduced (real and imaginary part) by one computed."""
    left = sorted(computed, key=_eig_key)
    want = sorted(printed, key=lambda p: (round(p[0].value, 9), round(p[1].value, 9)))
    return len(left) == len(want) and all(
        a.reproduced_by(z.real) and b.reproduced_by(z.imag) for z, (a, b) in zip(left, want, strict=True))


# --------------------------------------------------------------------------- transfer function


@dataclass(frozen=True)
class SlipResult:
    """One algebra-slip hypothesis for the printed transfer function, evaluated numerically.

    Attributes
    ----------
    name, description : str
    num, den : tuple of float
        The coefficients the slip predicts (the paper's normalization, leading
        denominator coefficient ``I_l I_m``).
    changed : tuple of str
        Coefficients the slip changes relative to the correct derivation
        (``"num s^1"``, ``"den s^3"``, …).
    reproduced : tuple of str
        Of those, the ones whose printed digits it reproduces.
    """

    name: str
    description: str
    num: tuple[float, ...]
    den: tuple[float, ...]
    changed: tuple[str, ...]
    reproduced: tuple[str, ...]

    @property
    def reproduces_printed(self) -> bool:
        """Every coefficient the slip changes comes out as printed (and it changes at least one)."""
        return bool(self.changed) and set(self.changed) == set(self.reproduced)


def _tf_parts(spec: ControllerSpec, plant: PlantParams) -> dict[str, float]:
    return {"kp1": float(spec.kp1), "kd1": float(spec.kd1), "kp2": float(spec.kp2),  # type: ignore[arg-type]
            "kd2": float(spec.kd2), "k": plant.k, "mu": plant.mu, "I_l": plant.I_l, "I_m": plant.I_m}  # type: ignore[arg-type]


def _slip_numerator_factor(v: dict[str, float], num: list[float], den: list[float]) -> tuple[list[float], list[float]]:
    # kp1 (kd1 s + k + kp2) I_l written for (kd1 s + kp1)(k + kp2) I_l
    return [v["I_l"] * v["kp1"] * v["kd1"], num[1]], den


def _slip_friction_times_k(v: dict[str, float], num: list[float], den: list[float]) -> tuple[list[float], list[float]]:
    # s^3: I_l kd2 + k mu written for I_l (kd2 + mu)
    return num, [den[0], v["I_l"] * v["kd2"] + v["k"] * v["mu"], *den[2:]]


def _slip_kd1_rounded(v: dict[str, float], num: list[float], den: list[float]) -> tuple[list[float], list[float]]:
    # kd1 = 10 (the value of the printed Jacobian) everywhere
    w = {**v, "kd1": 10.0}
    return _tf_formula(w)


def _slip_no_reference_derivative(
    v: dict[str, float], num: list[float], den: list[float]
) -> tuple[list[float], list[float]]:
    # x1d' not fed: only the proportional path reaches the numerator
    return [0.0, num[1]], den


def _slip_block_triangular(v: dict[str, float], num: list[float], den: list[float]) -> tuple[list[float], list[float]]:
    # denominator = I_m (s^2 + kd1 s + kp1)(s^2 + (mu + kd2)/I_m s + (k + kp2)/I_m): the paper's Jacobian
    p1 = np.array([1.0, v["kd1"], v["kp1"]])
    p2 = np.array([v["I_m"], v["mu"] + v["kd2"], v["k"] + v["kp2"]])
    return num, (v["I_l"] * np.convolve(p1, p2)).tolist()


def _slip_inertias_swapped(v: dict[str, float], num: list[float], den: list[float]) -> tuple[list[float], list[float]]:
    return _tf_formula({**v, "I_l": v["I_m"], "I_m": v["I_l"]})


def _slip_mu_equals_ten(v: dict[str, float], num: list[float], den: list[float]) -> tuple[list[float], list[float]]:
    return _tf_formula({**v, "mu": 10.0})


def _tf_formula(v: dict[str, float]) -> tuple[list[float], list[float]]:
    """The correct coefficients (the paper's normalization) from closed-form expressions."""
    il, im, k, mu = v["I_l"], v["I_m"], v["k"], v["mu"]
    kp1, kd1, kp2, kd2 = v["kp1"], v["kd1"], v["kp2"], v["kd2"]
    num = [il * kd1 * (k + kp2), il * kp1 * (k + kp2)]
    den = [il * im, il * (mu + kd2), il * (k + kp2) + im * k, k * (mu + kd2) + il * kd1 * (k + kp2),
           il * kp1 * (k + kp2)]
    return num, den


#: The algebra slips tested against the printed transfer function: (name, description, function).
TF_SLIPS: tuple[tuple[str, str, Callable[..., tuple[list[float], list[float]]]], ...] = (
    ("numerator factored wrongly",
     "the numerator written kp1 (kd1 s + k + kp2) I_l instead of (kd1 s + kp1)(k + kp2) I_l, "
     "so its s-term is I_l kp1 kd1", _slip_numerator_factor),
    ("friction times stiffness in the s³ term",
     "the s³ coefficient written I_l kd2 + k mu instead of I_l (kd2 + mu) "
     "(numerically the same as kd2 + 10, the rounded kd1 of the printed Jacobian)", _slip_friction_times_k),
    ("kd1 rounded to 10", "kd1 = 10 instead of 10.18 throughout (the value the printed Jacobian uses)",
     _slip_kd1_rounded),
    ("reference derivative not fed", "x1d' not fed into the law (x1d' ≡ 0): no s-term in the numerator",
     _slip_no_reference_derivative),
    ("block-triangular denominator",
     "the denominator taken from the paper's block-triangular Jacobian, "
     "I_l (s² + kd1 s + kp1)(I_m s² + (mu + kd2) s + k + kp2)", _slip_block_triangular),
    ("inertias swapped", "I_l and I_m exchanged throughout", _slip_inertias_swapped),
    ("friction 10", "mu = 10 instead of 0.1 throughout", _slip_mu_equals_ten),
)


@dataclass(frozen=True)
class TransferFunctionCheck:
    """The printed transfer function against flexjoint's derivation (see :func:`transfer_function_check`).

    Attributes
    ----------
    scale : float
        ``I_l I_m``: the derived monic coefficients times this are in the paper's
        normalization (its leading denominator coefficient is 0.3).
    num, den : tuple of float
        Derived coefficients in that normalization, highest power first.
    num_differs, den_differs : tuple of bool
        Coefficients whose printed digits the derivation does not reproduce.
    poles : tuple of complex
        Derived poles, 1/s.
    printed_den_roots : tuple of complex
        Roots of the printed denominator.
    printed_poles_are_roots : bool
        The printed poles are those roots to the printed digits.
    dc_gain, printed_dc_gain : float
        ``num(0)/den(0)`` derived (1: no steady-state error) and printed.
    slips : tuple of SlipResult
        Every tested hypothesis (:data:`TF_SLIPS`).
    """

    scale: float
    num: tuple[float, ...]
    den: tuple[float, ...]
    num_differs: tuple[bool, ...]
    den_differs: tuple[bool, ...]
    poles: tuple[complex, ...]
    printed_den_roots: tuple[complex, ...]
    printed_poles_are_roots: bool
    dc_gain: float
    printed_dc_gain: float
    slips: tuple[SlipResult, ...]

    @staticmethod
    def label(kind: str, i: int, n: int) -> str:
        """``"num s^1"``-style name of coefficient ``i`` of a degree ``n - 1`` polynomial."""
        return f"{kind} s^{n - 1 - i}"

    @property
    def differing(self) -> tuple[str, ...]:
        """Labels of the coefficients the derivation does not reproduce."""
        out = [self.label("num", i, len(self.num)) for i, d in enumerate(self.num_differs) if d]
        out += [self.label("den", i, len(self.den)) for i, d in enumerate(self.den_differs) if d]
        return tuple(out)

    @property
    def explained(self) -> dict[str, tuple[str, ...]]:
        """Differing coefficient → names of the slips that reproduce its printed digits."""
        out: dict[str, tuple[str, ...]] = {}
        for lab in self.differing:
            out[lab] = tuple(s.name for s in self.slips if s.reproduces_printed and lab in s.reproduced)
        return out


def transfer_function_check(plant: PlantParams | None = None) -> TransferFunctionCheck:
    """Compare the printed ``X1/X1d`` (published PD gains) with flexjoint's symbolic derivation.

    The derived transfer function (:func:`flexjoint.analysis.transfer_function`, monic)
    is scaled by ``I_l I_m`` to the paper's normalization. Each slip of
    :data:`TF_SLIPS` is evaluated with the same gains and plant; its coefficients
    that differ from the correct ones (beyond 1e-9 relative) are its changes, and it
    reproduces the printed transfer function where those changes round to the
    printed digits.

    Parameters
    ----------
    plant : PlantParams, optional
        The paper's plant by default.
    """
    from .analysis import transfer_function

    p = plant or PlantParams()
    rep = paper_reported()
    spec = paper_preset("pd-pd")
    tf = transfer_function(spec, p)
    scale = p.I_l * p.I_m
    num = tuple(c * scale for c in tf.num)
    den = tuple(c * scale for c in tf.den)
    num_differs = tuple(not pr.reproduced_by(c) for pr, c in zip(rep.tf_num, num, strict=True))
    den_differs = tuple(not pr.reproduced_by(c) for pr, c in zip(rep.tf_den, den, strict=True))
    v = _tf_parts(spec, p)
    base_num, base_den = _tf_formula(v)
    slips = []
    for name, text, fn in TF_SLIPS:
        s_num, s_den = fn(v, list(base_num), list(base_den))
        changed, reproduced = [], []
        for kind, pred, base, printed in (("num", s_num, base_num, rep.tf_num), ("den", s_den, base_den, rep.tf_den)):
            for i, (a, b) in enumerate(zip(pred, base, strict=True)):
                if abs(a - b) > 1e-9 * max(1.0, abs(b)):
                    lab = TransferFunctionCheck.label(kind, i, len(base))
                    changed.append(lab)
                    if printed[i].reproduced_by(a):
                        reproduced.append(lab)
        slips.append(SlipResult(name=name, description=text, num=tuple(s_num), den=tuple(s_den),
                                changed=tuple(changed), reproduced=tuple(reproduced)))
    roots = tuple(sorted((complex(z) for z in np.roots(_values(rep.tf_den))), key=_eig_key))
    return TransferFunctionCheck(
        scale=scale, num=num, den=den, num_differs=num_differs, den_differs=den_differs,
        poles=tuple(sorted(tf.poles, key=_eig_key)), printed_den_roots=roots,
        printed_poles_are_roots=_eigs_match(roots, rep.tf_poles),
        dc_gain=tf.dc_gain, printed_dc_gain=rep.tf_num[-1].value / rep.tf_den[-1].value,
        slips=tuple(slips),
    )


# --------------------------------------------------------------------------- Jacobian


@dataclass(frozen=True)
class JacobianCheck:
    """The printed error Jacobian against :func:`flexjoint.analysis.paper_jacobian`.

    Attributes
    ----------
    worst : bool
        The FLR worst case (every gain plus ``min(Δk^l, Δk^u)``) or the plain gains.
    matrix : ndarray, shape (4, 4)
        flexjoint's matrix with the published gains.
    eigs : tuple of complex
        Its eigenvalues.
    differing_entries : tuple of (int, int, float, float)
        ``(row, column, printed, flexjoint)`` of the entries whose printed digits
        flexjoint's matrix does not reproduce (0-based indices).
    kd1_from_entry, kd1_from_eigs : float
        The base gain ``kd1`` the printed matrix uses: from its ``(2, 2)`` entry
        ``-(kd1 + Δkd1)``, and from the printed link-block eigenvalues, whose real
        part is ``-(kd1 + Δkd1)/2``.
    kd1_published : float
    eigs_with_inferred : tuple of complex
        Eigenvalues of flexjoint's matrix with ``kd1`` set to :attr:`kd1_from_entry`.
    inferred_reproduces_eigs : bool
        Those reproduce every printed eigenvalue digit.
    printed_matrix_eigs : tuple of complex
        Eigenvalues of the printed (rounded) matrix.
    printed_eigs_are_of_printed_matrix : bool
        The printed eigenvalues are the printed matrix's, to the printed digits.
    """

    worst: bool
    matrix: Any
    eigs: tuple[complex, ...]
    differing_entries: tuple[tuple[int, int, float, float], ...]
    kd1_from_entry: float
    kd1_from_eigs: float
    kd1_published: float
    eigs_with_inferred: tuple[complex, ...]
    inferred_reproduces_eigs: bool
    printed_matrix_eigs: tuple[complex, ...]
    printed_eigs_are_of_printed_matrix: bool


def jacobian_check(worst: bool = False) -> JacobianCheck:
    """Which gains the printed Jacobian (without or with the FLR worst case) really uses.

    Parameters
    ----------
    worst : bool
        Check the printed FLR worst-case matrix instead of the plain one.
    """
    from .analysis import paper_jacobian

    rep = paper_reported()
    printed = rep.jacobian_worst if worst else rep.jacobian
    printed_eigs = rep.jacobian_worst_eigs if worst else rep.jacobian_eigs
    spec = paper_preset("fuzzy-fuzzy")
    pj = paper_jacobian(spec, fuzzy_worst=worst)
    m = np.array(pj.matrix)
    differing = tuple(
        (i, j, printed[i][j].value, float(m[i, j]))
        for i in range(4) for j in range(4) if not printed[i][j].reproduced_by(float(m[i, j]))
    )
    dkd1 = min(spec.flr1.kd) if (worst and spec.flr1 is not None) else 0.0
    kd1_entry = -printed[1][1].value - dkd1
    link = [complex(a.value, b.value) for a, b in printed_eigs]
    # the link block's pair: the eigenvalues whose modulus² equals the (2, 1) entry's magnitude
    k_eff = -printed[1][0].value
    pair = min(link, key=lambda z: abs(abs(z) ** 2 - k_eff))
    kd1_eigs = -2.0 * pair.real - dkd1
    gains = list(pj.gains)
    gains[1] = kd1_entry + dkd1
    with_inferred = paper_jacobian(tuple(gains))
    pm = np.array([[x.value for x in row] for row in printed])
    pm_eigs = tuple(complex(z) for z in np.linalg.eigvals(pm))
    return JacobianCheck(
        worst=worst, matrix=m, eigs=pj.eigs, differing_entries=differing,
        kd1_from_entry=kd1_entry, kd1_from_eigs=kd1_eigs, kd1_published=float(spec.kd1),  # type: ignore[arg-type]
        eigs_with_inferred=with_inferred.eigs,
        inferred_reproduces_eigs=_eigs_match(with_inferred.eigs, printed_eigs),
        printed_matrix_eigs=tuple(sorted(pm_eigs, key=_eig_key)),
        printed_eigs_are_of_printed_matrix=_eigs_match(pm_eigs, printed_eigs),
    )


# --------------------------------------------------------------------------- costs


@dataclass(frozen=True)
class CostRatios:
    """Printed over reproduced cost per controller (see :func:`cost_ratios`).

    Attributes
    ----------
    reproduced : dict of str to float
        ``J`` with the published gains, step reference, no disturbance (rad).
    ratio : dict of str to float
        Printed ``J`` over reproduced ``J``.
    fuzzy_over_pd_printed, fuzzy_over_pd_reproduced : float
        ``J(fuzzy-fuzzy) / J(pd-pd)``, printed and reproduced.
    """

    reproduced: dict[str, float]
    ratio: dict[str, float]
    fuzzy_over_pd_printed: float
    fuzzy_over_pd_reproduced: float

    @property
    def fuzzy_over_pd_agrees(self) -> bool:
        """The printed fuzzyPD/PD ratio is reproduced to the precision the printed costs carry."""
        rep = paper_reported()
        a, b = rep.costs["fuzzy-fuzzy"], rep.costs["pd-pd"]
        # ratio of two numbers each known to ± half a unit
        tol = self.fuzzy_over_pd_printed * (a.half_unit / a.value + b.half_unit / b.value)
        return abs(self.fuzzy_over_pd_reproduced - self.fuzzy_over_pd_printed) <= tol


def cost_ratios(costs: Mapping[str, float] | None = None) -> CostRatios:
    """Printed over reproduced costs of the four cascaded variants.

    Parameters
    ----------
    costs : mapping of str to float, optional
        Reproduced ``J`` per variant; by default simulated here with the published
        gains (:func:`flexjoint.simulate`, step reference, no disturbance).
    """
    from .simulate import simulate

    rep = paper_reported()
    got = dict(costs) if costs is not None else {n: simulate(paper_preset(n)).cost for n in CASCADES}
    ratio = {n: rep.costs[n].value / got[n] for n in CASCADES}
    return CostRatios(
        reproduced={n: float(got[n]) for n in CASCADES}, ratio=ratio,
        fuzzy_over_pd_printed=rep.costs["fuzzy-fuzzy"].value / rep.costs["pd-pd"].value,
        fuzzy_over_pd_reproduced=got["fuzzy-fuzzy"] / got["pd-pd"],
    )


# --------------------------------------------------------------------------- single PD


@dataclass(frozen=True)
class SinglePDCheck:
    """What the published single-PD gains do (see :func:`single_pd_check`).

    Attributes
    ----------
    diverged : dict of str to bool
        Per integrator (``euler``, ``rk4``, ``exact``): the 10 s step episode diverges.
    diverged_at_s : dict of str to float or None
        Time of the last valid state, s.
    cost : dict of str to float
        ``J`` (``inf`` where diverged).
    continuous_eigs : tuple of complex
        Eigenvalues of the true loop linearized at its equilibrium, 1/s.
    spectral_radius : dict of str to float
        Of the one-control-period map, ``euler`` (the simulator's) and ``zoh``.
    """

    diverged: dict[str, bool]
    diverged_at_s: dict[str, float | None]
    cost: dict[str, float]
    continuous_eigs: tuple[complex, ...]
    spectral_radius: dict[str, float]

    @property
    def max_real_eig(self) -> float:
        """Largest real part of the continuous eigenvalues, 1/s (> 0: unstable in continuous time)."""
        return max(z.real for z in self.continuous_eigs)


def single_pd_check() -> SinglePDCheck:
    """Simulate the published single PD under each integrator and linearize its loop."""
    from .analysis import discretize, linearize
    from .simulate import SimConfig, simulate

    spec = paper_preset("single-pd")
    div, at, cost = {}, {}, {}
    for integ in ("euler", "rk4", "exact"):
        tr = simulate(spec, config=SimConfig(integrator=integ))
        div[integ] = tr.diverged
        at[integ] = float(tr.t[-1]) if tr.diverged else None
        cost[integ] = tr.cost
    lin = linearize(spec)
    return SinglePDCheck(
        diverged=div, diverged_at_s=at, cost=cost, continuous_eigs=lin.eigs,
        spectral_radius={m: discretize(lin, m).spectral_radius for m in ("euler", "zoh")},
    )


# --------------------------------------------------------------------------- the table


@dataclass(frozen=True)
class ComparisonRow:
    """One row of the side-by-side table.

    ``to_dict`` gives the five keys of ``results.json["paper_comparison"]``; ``key`` and
    ``source`` (what computed ``reproduced``) go to ``results.json["paper_comparison_trace"]``.
    """

    key: str
    quantity: str
    paper: Any
    reproduced: Any
    difference: Any
    explanation: str
    source: str

    def to_dict(self) -> dict[str, Any]:
        """The five keys ``quantity, paper, reproduced, difference, explanation``."""
        return {"quantity": self.quantity, "paper": self.paper, "reproduced": self.reproduced,
                "difference": self.difference, "explanation": self.explanation}

    def trace(self) -> dict[str, str]:
        """``{"key", "quantity", "computed_by"}``."""
        return {"key": self.key, "quantity": self.quantity, "computed_by": self.source}


def numeric_difference(reproduced: float, paper: float) -> dict[str, float | None]:
    """``{"absolute": reproduced - paper, "relative": (reproduced - paper)/|paper|}`` (``None`` if paper is 0)."""
    d = float(reproduced) - float(paper)
    return {"absolute": d, "relative": d / abs(paper) if paper != 0 and math.isfinite(d) else None}


def _list_difference(reproduced: Sequence[float], paper: Sequence[float]) -> dict[str, list[float | None]]:
    diffs = [numeric_difference(a, b) for a, b in zip(reproduced, paper, strict=True)]
    return {"absolute": [d["absolute"] for d in diffs], "relative": [d["relative"] for d in diffs]}


def _pairs(zs: Sequence[complex]) -> list[list[float]]:
    return [[float(z.real), float(z.imag)] for z in zs]


def match_order(values: Sequence[complex], like: Sequence[complex]) -> list[complex]:
    """``values`` reordered to follow ``like``: each entry of ``like`` in turn takes the nearest unused value."""
    left = list(values)
    out = []
    for target in like:
        i = min(range(len(left)), key=lambda k: (abs(left[k] - target), k))
        out.append(left.pop(i))
    return out + left


def _eig_difference(reproduced: Sequence[complex], paper: Sequence[complex]) -> dict[str, list[float]]:
    """``|z_r − z_p|`` and ``|z_r − z_p| / |z_p|`` with ``reproduced`` already in ``paper``'s order."""
    return {"absolute": [abs(x - y) for x, y in zip(reproduced, paper, strict=True)],
            "relative": [abs(x - y) / abs(y) for x, y in zip(reproduced, paper, strict=True)]}


def _g(v: float, digits: int = 4) -> str:
    return "diverged" if math.isinf(v) else f"{v:.{digits}g}"


def _eig_text(zs: Sequence[complex]) -> str:
    seen, out = set(), []
    for z in sorted(zs, key=_eig_key):
        key = (round(z.real, 6), round(abs(z.imag), 6))
        if key in seen:
            continue
        seen.add(key)
        out.append(f"{z.real:.4f} ± {abs(z.imag):.4f}j" if abs(z.imag) > 1e-12 else f"{z.real:.4f}")
    return ", ".join(out)


@dataclass(frozen=True)
class ComparisonInputs:
    """What :func:`paper_comparison` needs beyond what it simulates itself.

    Attributes
    ----------
    eval_seeds : sequence of int
        Disturbance seeds of the uniform-disturbance means.
    sensitivity : Any, optional
        :class:`flexjoint.sensitivity.SensitivityResult` (closest convention variants).
    tuning : mapping, optional
        ``results.json["studies"]["paper"]`` of a ``reproduce`` run (the paper tuner's
        protocol): stage budgets and best-so-far curves.
    tuned_costs : mapping, optional
        ``results.json["evaluation"]["paper_protocol"]`` (the rerun protocol's tuned
        controllers' costs).
    """

    eval_seeds: Sequence[int]
    sensitivity: Any = None
    tuning: Mapping[str, Any] | None = None
    tuned_costs: Mapping[str, Any] | None = None


def episodes_to_within(best_so_far: Sequence[float], fraction: float) -> int | None:
    """First episode (1-based) whose best-so-far cost is within ``fraction`` of the final best."""
    a = np.asarray(best_so_far, dtype=float)
    if a.size == 0 or not np.isfinite(a[-1]):
        return None
    ok = np.nonzero(a <= a[-1] * (1.0 + fraction))[0]
    return int(ok[0]) + 1


def x3_reversals(t: Any, x3: Any, until: float) -> int:
    """Direction reversals of the motor angle ``x3`` (sign changes of its increments) for ``t < until``."""
    mask = np.asarray(t) < until
    d = np.diff(np.asarray(x3)[mask])
    s = np.sign(d[d != 0])
    return int(np.count_nonzero(s[1:] != s[:-1]))


def paper_comparison(inputs: ComparisonInputs) -> list[ComparisonRow]:
    """Every printed quantity side by side with flexjoint's value and the reason for the difference.

    Parameters
    ----------
    inputs : ComparisonInputs

    Returns
    -------
    list of ComparisonRow
        At least one row per printed quantity of ``data/paper_reported.toml``; the
        tuning rows need ``inputs.tuning`` and ``inputs.tuned_costs``.
    """
    from .simulate import simulate, simulate_batch

    rep = paper_reported()
    rows: list[ComparisonRow] = []
    seeds = np.asarray(list(inputs.eval_seeds), dtype=np.int64)
    step = {n: simulate(paper_preset(n)) for n in CASCADES}
    ratios = cost_ratios({n: step[n].cost for n in CASCADES})
    closest = ""
    sens = inputs.sensitivity
    if sens is not None:
        best = sens.closest[0] if sens.closest else None
        if best is not None:
            v = sens.variant(best)
            closest = (f" The closest single change of convention is {v.label} "
                       f"({', '.join(f'{_PAPER_NAMES[n]} {v.costs[n]:.3f}' for n in CASCADES)}); "
                       + ("it reproduces the printed costs." if sens.any_reproduces
                          else "no convention variant reproduces the printed costs."))
    agree = "agrees with" if ratios.fuzzy_over_pd_agrees else "differs from"
    for n in CASCADES:
        pr = rep.costs[n]
        retuned = n in rep.retuned
        expl = (f"Printed/reproduced = {ratios.ratio[n]:.3f}. ")
        if retuned:
            expl += ("The paper re-tuned this ablation and did not publish its gains; flexjoint uses the "
                     "published fuzzy+fuzzy gains with this regulator switched off, so only the order of "
                     "magnitude is comparable.")
        else:
            expl += (f"The printed fuzzy+fuzzy/PD+PD ratio {ratios.fuzzy_over_pd_printed:.4f} {agree} the "
                     f"reproduced {ratios.fuzzy_over_pd_reproduced:.4f}: both printed costs are about "
                     f"{ratios.ratio['pd-pd']:.2f}× the reproduced ones, a common scale of the cost "
                     "(a convention), not a difference between the controllers.")
        rows.append(ComparisonRow(
            key=f"cost_{n}", quantity=f"cost J of {_PAPER_NAMES[n]}, step, no disturbance (rad; printed as −{pr.text})",
            paper=pr.value, reproduced=step[n].cost, difference=numeric_difference(step[n].cost, pr.value),
            explanation=expl + closest,
            source=f"flexjoint.simulate(paper_preset({n!r})).cost",
        ))
    for n in CASCADES:
        pr = rep.costs[n]
        b = simulate_batch(paper_preset(n), seeds=seeds, disturbance="uniform")
        mean = float(np.mean(b.cost))
        rows.append(ComparisonRow(
            key=f"cost_uniform_{n}",
            quantity=(f"cost J of {_PAPER_NAMES[n]}, step, uniform ±10 rad/s² disturbance, "
                      f"mean of {seeds.size} seeds (rad)"),
            paper=pr.value, reproduced=mean, difference=numeric_difference(mean, pr.value),
            explanation=(f"The paper does not say whether the disturbance was on. With it the mean cost is "
                         f"{mean / step[n].cost:.3f}× the undisturbed one (standard deviation "
                         f"{float(np.std(b.cost)):.3f} rad over the seeds); printed/reproduced = "
                         f"{pr.value / mean:.3f}."),
            source=(f"flexjoint.simulate_batch(paper_preset({n!r}), seeds=eval_seeds, "
                    "disturbance='uniform').cost.mean()"),
        ))
    rows.append(ComparisonRow(
        key="cost_ratio", quantity="cost ratio fuzzy+fuzzy / PD+PD, step, no disturbance",
        paper=ratios.fuzzy_over_pd_printed, reproduced=ratios.fuzzy_over_pd_reproduced,
        difference=numeric_difference(ratios.fuzzy_over_pd_reproduced, ratios.fuzzy_over_pd_printed),
        explanation=(f"The ratio {agree} the printed one within the precision of the printed costs "
                     f"(±{rep.costs['fuzzy-fuzzy'].half_unit:g} each): the controllers compare as in the paper, "
                     "the absolute costs do not."),
        source="flexjoint.paper.cost_ratios().fuzzy_over_pd_reproduced",
    ))
    # ----------------------------------------------------------------- step metrics
    ff, pd = step["fuzzy-fuzzy"], step["pd-pd"]
    for n, tr in (("fuzzy-fuzzy", ff), ("pd-pd", pd)):
        pr = rep.overshoot_pct[n]
        ov = float(tr.metrics.overshoot_pct or 0.0)
        if n == "pd-pd":
            expl = (f"The paper says PD has no overshoot; flexjoint's PD overshoots by {ov:.2g} %, "
                    f"i.e. {ov / 100:.2g} rad: none to the eye.")
        else:
            expl = f"Both show fuzzyPD overshooting (peak x1 − 1 = {ov / 100:.4f} rad here)."
            if sens is not None:
                lo, hi = sens.overshoot_range(n)
                reach = "a range that contains" if lo <= pr.value <= hi else "a range that does not contain"
                expl += (f" Across the convention variants of the sensitivity table the overshoot lies in "
                         f"[{lo:.3g}, {hi:.3g}] %, {reach} the printed value.")
        rows.append(ComparisonRow(
            key=f"overshoot_{n}", quantity=f"overshoot of {'fuzzyPD' if n == 'fuzzy-fuzzy' else 'PD'}, step (%)",
            paper=pr.value, reproduced=ov, difference=numeric_difference(ov, pr.value), explanation=expl,
            source=f"flexjoint.simulate(paper_preset({n!r})).metrics.overshoot_pct",
        ))
    ts_f, ts_p = ff.metrics.settling_time_s, pd.metrics.settling_time_s
    faster = "fuzzy-fuzzy" if (ts_f or math.inf) < (ts_p or math.inf) else "pd-pd"
    rows.append(ComparisonRow(
        key="faster_settling", quantity="which settles faster (2 % band), step",
        paper="fuzzyPD" if rep.faster_settling == "fuzzy-fuzzy" else "PD",
        reproduced=(f"{'fuzzyPD' if faster == 'fuzzy-fuzzy' else 'PD'} "
                    f"({_g(ts_f or math.nan)} s vs {_g(ts_p or math.nan)} s)"),
        difference="agrees" if faster == rep.faster_settling else "differs",
        explanation=f"2 % settling times: fuzzyPD {_g(ts_f or math.nan)} s, PD {_g(ts_p or math.nan)} s.",
        source="flexjoint.simulate(paper_preset(name)).metrics.settling_time_s",
    ))
    from .analysis import linearize, transfer_function

    for n, tr in (("pd-pd", pd), ("fuzzy-fuzzy", ff)):
        pr = rep.equilibrium_error[n]
        e_end = float(tr.signals["e1"][-1])
        b = simulate_batch(paper_preset(n), seeds=seeds, disturbance="uniform", record=True)
        e_dist = np.asarray(b.signals)[:, -1, 2]
        slow = max(z.real for z in linearize(paper_preset(n)).eigs)
        dc = transfer_function(paper_preset(n)).dc_gain
        rows.append(ComparisonRow(
            key=f"equilibrium_error_{n}",
            quantity=f"equilibrium error e1 of {'PD' if n == 'pd-pd' else 'fuzzyPD'} at the end of the step (rad)",
            paper=pr.value, reproduced=e_end, difference=numeric_difference(e_end, pr.value),
            explanation=(f"Without disturbance the error at t = {tr.t_control[-1]:.2f} s is at rounding level: "
                         f"the linear loop has DC gain {dc:.6g} (no steady-state error) and its slowest mode "
                         f"decays as e^({slow:.2f} t). "
                         f"Under the uniform disturbance e1 at that instant has mean {float(np.mean(e_dist)):.2g} and "
                         f"standard deviation {float(np.std(e_dist)):.2g} rad over {seeds.size} seeds: the printed "
                         "value matches neither setting."),
            source=f"flexjoint.simulate(paper_preset({n!r})).signals['e1'][-1]",
        ))
    until = min(ts_f or 2.0, ts_p or 2.0)
    until = max(until, 0.5)
    rev_f, rev_p = x3_reversals(ff.t, ff.states[:, 2], until), x3_reversals(pd.t, pd.states[:, 2], until)
    tv_f = float(np.abs(np.diff(ff.states[ff.t < until, 3])).sum())
    tv_p = float(np.abs(np.diff(pd.states[pd.t < until, 3])).sum())
    smoother = "fuzzy-fuzzy" if tv_f < tv_p else "pd-pd"
    rows.append(ComparisonRow(
        key="x3_smoothness", quantity=f"x3 oscillation while reaching (first {until:.3g} s): which is smoother",
        paper="fuzzyPD" if rep.smoother_x3 == "fuzzy-fuzzy" else "PD",
        reproduced=(f"{'fuzzyPD' if smoother == 'fuzzy-fuzzy' else 'PD'}: motor-velocity total variation "
                    f"{tv_f:.4g} vs {tv_p:.4g} rad/s; x3 reverses {rev_f} vs {rev_p} times"),
        difference="agrees" if smoother == rep.smoother_x3 else "differs",
        explanation="Total variation of x4 and direction reversals of x3 on the Euler grid, fuzzyPD vs PD.",
        source="flexjoint.paper.x3_reversals(traj.t, traj.states[:, 2], until)",
    ))
    from .fuzzy import KD_RULES, KP_RULES

    c1 = float(np.corrcoef(ff.signals["dkp1"], ff.signals["dkd1"])[0, 1])
    c2 = float(np.corrcoef(ff.signals["dkp2"], ff.signals["dkd2"])[0, 1])
    mirrored = bool(np.array_equal(np.asarray(KD_RULES), 4 - np.asarray(KP_RULES)))
    rows.append(ComparisonRow(
        key="gain_adjustments", quantity="ΔKp and ΔKd during the step (fuzzyPD)",
        paper="opposite directions", reproduced=f"correlation {c1:.4f} (FLR1), {c2:.4f} (FLR2)",
        difference="agrees" if (c1 < 0 and c2 < 0) == (rep.gain_adjustments == "opposite") else "differs",
        explanation=("The Δkd rule table is the Δkp table with every term mirrored (NB ↔ PB)"
                     if mirrored else "The rule tables are not mirror images")
        + ", so for each regulator Δkd is a decreasing affine function of Δkp at every input: "
          "they always move in opposite directions.",
        source="numpy.corrcoef(simulate(paper_preset('fuzzy-fuzzy')).signals['dkp1'], ...['dkd1'])",
    ))
    sine = {n: simulate(paper_preset(n), reference="sine").cost for n in ("fuzzy-fuzzy", "pd-pd")}
    sine_u = {n: float(np.mean(simulate_batch(paper_preset(n), seeds=seeds, disturbance="uniform",
                                              reference="sine").cost)) for n in ("fuzzy-fuzzy", "pd-pd")}
    smaller = "fuzzy-fuzzy" if sine["fuzzy-fuzzy"] < sine["pd-pd"] else "pd-pd"
    rows.append(ComparisonRow(
        key="sine", quantity="sine tracking: which has the smaller overall error",
        paper="fuzzyPD" if rep.sine_smaller_error == "fuzzy-fuzzy" else "PD",
        reproduced=(f"{'fuzzyPD' if smaller == 'fuzzy-fuzzy' else 'PD'}: J = {sine['fuzzy-fuzzy']:.4f} vs "
                    f"{sine['pd-pd']:.4f} rad"),
        difference=numeric_difference(sine["fuzzy-fuzzy"], sine["pd-pd"]),
        explanation=(f"fuzzyPD's cost relative to PD's (difference column). Under the uniform disturbance the means "
                     f"are {sine_u['fuzzy-fuzzy']:.4f} vs {sine_u['pd-pd']:.4f} rad. "
                     + ("The claim holds." if smaller == rep.sine_smaller_error else
                        "The claim does not hold with the published gains.")),
        source="flexjoint.simulate(paper_preset(name), reference='sine').cost",
    ))
    sp = single_pd_check()
    words = {i: (f"diverges at t = {sp.diverged_at_s[i]:.3g} s" if sp.diverged[i] else f"J = {_g(sp.cost[i])} rad")
             for i in sp.diverged}
    rows.append(ComparisonRow(
        key="single_pd", quantity=f"single PD, kp = {rep.single_pd_gains[0].text}, kd = {rep.single_pd_gains[1].text}",
        paper=rep.single_pd_behaviour,
        reproduced=f"Euler: {words['euler']}; RK4: {words['rk4']}; exact: {words['exact']}",
        difference="differs" if any(sp.diverged.values()) else "agrees",
        explanation=(f"The loop is unstable in continuous time already: eigenvalues {_eig_text(sp.continuous_eigs)} "
                     f"(largest real part {sp.max_real_eig:+.3f} 1/s); the one-period map has spectral radius "
                     f"{sp.spectral_radius['euler']:.4f} (Euler) and {sp.spectral_radius['zoh']:.4f} (exact "
                     "zero-order hold). The divergence is not an integrator artefact, and a loop with these "
                     "eigenvalues cannot oscillate with constant magnitude."),
        source="flexjoint.paper.single_pd_check()",
    ))
    # ----------------------------------------------------------------- transfer function
    tfc = transfer_function_check()
    explained = tfc.explained
    parts = []
    for lab in tfc.differing:
        names = explained.get(lab, ())
        parts.append(f"{lab}: " + ("; ".join(
            f"reproduced by '{s.name}' ({s.description})" for s in tfc.slips if s.name in names)
            if names else "no tested slip reproduces the printed digits"))
    n_tested = len(tfc.slips)
    tf_expl = (f"Printed and derived (scaled by I_l·I_m = {tfc.scale:g}, the paper's normalization) differ in "
               f"{', '.join(tfc.differing) or 'no coefficient'}. " + " ".join(p + "." for p in parts)
               + f" ({n_tested} slips tested numerically; only those reproducing the printed digits are named.)")
    rows.append(ComparisonRow(
        key="tf_num", quantity="transfer function X1/X1d (published PD gains): numerator, highest power first",
        paper=_values(rep.tf_num), reproduced=list(tfc.num), difference=_list_difference(tfc.num, _values(rep.tf_num)),
        explanation=tf_expl, source="flexjoint.analysis.transfer_function(paper_preset('pd-pd')).num × I_l·I_m",
    ))
    rows.append(ComparisonRow(
        key="tf_den", quantity="transfer function X1/X1d: denominator, highest power first",
        paper=_values(rep.tf_den), reproduced=list(tfc.den), difference=_list_difference(tfc.den, _values(rep.tf_den)),
        explanation=tf_expl, source="flexjoint.analysis.transfer_function(paper_preset('pd-pd')).den × I_l·I_m",
    ))
    rows.append(ComparisonRow(
        key="tf_poles", quantity="transfer function X1/X1d: poles (1/s)",
        paper=_pairs(_complex(rep.tf_poles)), reproduced=_pairs(match_order(tfc.poles, _complex(rep.tf_poles))),
        difference=_eig_difference(match_order(tfc.poles, _complex(rep.tf_poles)), _complex(rep.tf_poles)),
        explanation=(("The printed poles are the roots of the printed denominator to the printed digits, "
                      if tfc.printed_poles_are_roots else "The printed poles are not the roots of the printed "
                      "denominator, ")
                     + f"so they carry its coefficient differences. Derived: {_eig_text(tfc.poles)}."),
        source="flexjoint.analysis.transfer_function(paper_preset('pd-pd')).poles",
    ))
    rows.append(ComparisonRow(
        key="tf_dc_gain", quantity="transfer function X1/X1d: DC gain num(0)/den(0)",
        paper=tfc.printed_dc_gain, reproduced=tfc.dc_gain,
        difference=numeric_difference(tfc.dc_gain, tfc.printed_dc_gain),
        explanation=(f"The derived loop has DC gain {tfc.dc_gain:.6g}: no steady-state error. The printed "
                     f"constants differ, so the printed transfer function would leave a "
                     f"{100 * (1 - tfc.printed_dc_gain):+.3f} % error on a step."),
        source="flexjoint.analysis.transfer_function(paper_preset('pd-pd')).dc_gain",
    ))
    # ----------------------------------------------------------------- Jacobians
    for worst in (False, True):
        jc = jacobian_check(worst)
        printed = rep.jacobian_worst if worst else rep.jacobian
        peigs = rep.jacobian_worst_eigs if worst else rep.jacobian_eigs
        label = "FLR worst case" if worst else "without FLRs"
        pmat = np.array([[x.value for x in row] for row in printed])
        diff_txt = "; ".join(f"entry ({i + 1}, {j + 1}): printed {a:g}, flexjoint {b:.6g}"
                             for i, j, a, b in jc.differing_entries) or "none"
        rows.append(ComparisonRow(
            key=f"jacobian{'_worst' if worst else ''}", quantity=f"paper's error Jacobian, {label}",
            paper=[[x.value for x in row] for row in printed], reproduced=np.asarray(jc.matrix).tolist(),
            difference={"absolute": (np.asarray(jc.matrix) - pmat).tolist(), "relative": None},
            explanation=(f"Entries whose printed digits differ: {diff_txt}. The printed matrix uses kd1 = "
                         f"{jc.kd1_from_entry:.4g} (from its (2, 2) entry), the published gain is "
                         f"{jc.kd1_published:g}."),
            source=f"flexjoint.analysis.paper_jacobian(paper_preset('fuzzy-fuzzy'), fuzzy_worst={worst}).matrix",
        ))
        rows.append(ComparisonRow(
            key=f"jacobian{'_worst' if worst else ''}_eigs",
            quantity=f"eigenvalues of the paper's Jacobian, {label} (1/s)",
            paper=_pairs(_complex(peigs)), reproduced=_pairs(match_order(jc.eigs, _complex(peigs))),
            difference=_eig_difference(match_order(jc.eigs, _complex(peigs)), _complex(peigs)),
            explanation=(f"The printed link-block eigenvalues have real part −(kd1 + Δkd1)/2 with kd1 = "
                         f"{jc.kd1_from_eigs:.4g}, the same rounded gain as the matrix. With kd1 = "
                         f"{jc.kd1_from_entry:.4g} flexjoint's eigenvalues are {_eig_text(jc.eigs_with_inferred)}, "
                         + ("which reproduce every printed digit. " if jc.inferred_reproduces_eigs else
                            "which still differ from the printed ones. ")
                         + ("The printed eigenvalues are those of the printed, rounded matrix "
                            f"({_eig_text(jc.printed_matrix_eigs)})."
                            if jc.printed_eigs_are_of_printed_matrix else
                            "They are not the eigenvalues of the printed matrix.")),
            source=f"flexjoint.analysis.paper_jacobian(paper_preset('fuzzy-fuzzy'), fuzzy_worst={worst}).eigs",
        ))
    rows += tuning_comparison(inputs.tuning, inputs.tuned_costs)
    return rows


def tuning_comparison(
    tuning: Mapping[str, Any] | None, tuned_costs: Mapping[str, Any] | None,
) -> list[ComparisonRow]:
    """The rows of the paper's tuning claims, from a ``reproduce`` run's paper-protocol studies.

    Parameters
    ----------
    tuning : mapping, optional
        ``results.json["studies"]["paper"]``: ``{"stages": {name: {"episodes", "best_cost",
        "best_so_far", …}}}``.
    tuned_costs : mapping, optional
        ``results.json["evaluation"]["paper_protocol"]``: ``{controller: {"cost_step", …}}``.
    """
    rep = paper_reported()
    rows: list[ComparisonRow] = []
    if tuning is not None:
        stages = tuning.get("stages", {})
        eps = {s: int(stages[s]["episodes"]) for s in ("stage1", "stage2") if s in stages}
        per = rep.episodes_per_stage.value
        rows.append(ComparisonRow(
            key="episodes_per_stage", quantity="BO episodes per tuning stage (paper protocol)",
            paper=per, reproduced=float(eps.get("stage1", 0)),
            difference=numeric_difference(eps.get("stage1", 0), per),
            explanation=("flexjoint's rerun of the paper protocol (tuner 'paper', GP-UCB κ = 2.576) ran "
                         + ", ".join(f"{v} episodes in {k}" for k, v in eps.items())
                         + ("; --quick runs fewer." if eps.get("stage1", 0) < per else ", the paper's budget.")),
            source="results['studies']['paper']['stages'][stage]['episodes']",
        ))
        within = {}
        for s in ("stage1", "stage2"):
            if s in stages:
                within[s] = episodes_to_within(stages[s]["best_so_far"], 0.10)
        rows.append(ComparisonRow(
            key="convergence",
            quantity="episodes until the paper tuner is within 10 % of its final best (stage 1, stage 2)",
            paper=rep.convergence_claim, reproduced=[within.get("stage1"), within.get("stage2")],
            difference="see explanation",
            explanation=("Counted on the best-so-far curves of this run's paper-protocol studies "
                         f"(final best {stages.get('stage1', {}).get('best_cost', math.nan):.4g} rad in stage 1, "
                         f"{stages.get('stage2', {}).get('best_cost', math.nan):.4g} rad in stage 2, each a single "
                         "episode under the tuning disturbance). 'Within 10 % of its own final best' says "
                         "nothing about how good that best is: the report's 'What better tuning achieves' "
                         "compares the tuned gains with flexjoint's tuner."),
            source="flexjoint.paper.episodes_to_within(best_so_far, 0.10)",
        ))
    if tuned_costs is not None:
        a, b = rep.better_ablation, rep.better_than
        ca = tuned_costs[a]["cost_step"]
        cb = tuned_costs[b]["cost_step"]
        ca = math.inf if ca is None else float(ca)
        cb = math.inf if cb is None else float(cb)
        better = a if ca < cb else b
        rows.append(ComparisonRow(
            key="better_ablation", quantity=f"tuned {_PAPER_NAMES[a]} vs tuned {_PAPER_NAMES[b]} (paper protocol)",
            paper=f"{_PAPER_NAMES[a]} slightly better",
            reproduced=f"{_PAPER_NAMES[better]} better: J = {_g(ca)} vs {_g(cb)} rad",
            difference=numeric_difference(ca, cb) if math.isfinite(ca) and math.isfinite(cb) else "n/a",
            explanation=("Costs of this run's paper-protocol tuned controllers, step, no disturbance (difference: "
                         f"{_PAPER_NAMES[a]} relative to {_PAPER_NAMES[b]}). Both ablations start from the same "
                         "stage-1 gains; which one wins depends on the tuning run (seed, budget)."),
            source="results['evaluation']['paper_protocol'][name]['cost_step']",
        ))
    return rows
