"""The rows of ``flexjoint benchmark``: a registry of benchmark entries.

A :class:`BenchmarkEntry` names one controller row: the controller it simulates, its
published gains (the paper's controllers), how its tuned gains are found
(:class:`StudyTuning`: resumable studies, one tuner after another when a tuner refuses)
and whether it is available in this installation. Adding a row is one
:func:`register_entry` call; :func:`benchmark_entries` lists the rows in report order:
the paper's five controllers, then every other registered controller family's controllers
(:func:`flexjoint.families.controller_names`, e.g. the classical baselines), then the
entries registered here.

Interval type-2 rows (``fuzzy-fuzzy/it2-km``, ``pd-fuzzy/it2-nt``, …; docs/type2.md) come
from :func:`it2_entries` (``flexjoint benchmark --flr-type it2``): the fuzzy controllers with
IT2 regulators, tuned like their type-1 rows (stage 2 after pd-pd, the same tuner and
budget) with the footprint in the search space, and "published" gains = the paper's FLR
bounds with the default footprint.

Example (a row of one's own)::

    from flexjoint.benchmark import BenchmarkEntry, StudyTuning, register_entry
    from flexjoint.tuning import flr_space
    from flexjoint.tuning.space import with_footprint
    register_entry(BenchmarkEntry(
        name="fuzzy-fuzzy/it2-km-wide", controller="fuzzy-fuzzy",
        tuning=StudyTuning(space=lambda tuned: with_footprint(flr_space("fuzzy-fuzzy", tuned["pd-pd"]), "km",
                                                              bounds={"flr1_blur": (0.0, 0.9)}),
                           after=("pd-pd",)),
    ))
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

from ..errors import ConfigError

__all__ = [
    "BenchmarkEntry",
    "StudyTuning",
    "benchmark_entries",
    "it2_entries",
    "register_entry",
]


def _default_tuners() -> tuple[str, ...]:
    from ..tuning.tuners import DEFAULT_TUNER

    return (DEFAULT_TUNER, "paper") if DEFAULT_TUNER != "paper" else ("paper",)


@dataclass(frozen=True)
class StudyTuning:
    """How an entry's tuned gains are found: one resumable study per tuner tried.

    Attributes
    ----------
    space : callable
        ``space(tuned) -> SearchSpace``: the search space, given the tuned controller specs
        of the entries named in ``after`` (``tuned["pd-pd"]`` for stage 2).
    after : tuple of str
        Entries whose tuned gains the space needs (they are tuned first).
    budget : int
        The study's budget in stage budgets (``benchmark --budget``): the paper's fuzzy
        controllers take 1 after pd-pd's 1, so 2 in total; a controller tuned in one study
        gets 2, the same as the fuzzy controller.
    tuners : tuple of str
        Tuners tried in order: the next one runs when a tuner refuses to run (``safe-bo``
        when no gain set of the box passes its stability check). Default: flexjoint's
        default tuner, then the paper's.
    """

    space: Callable[[Mapping[str, Any]], Any]
    after: tuple[str, ...] = ()
    budget: int = 2
    tuners: tuple[str, ...] = field(default_factory=_default_tuners)

    def __post_init__(self) -> None:
        if not callable(self.space):
            raise ConfigError("StudyTuning.space must be callable: space(tuned) -> SearchSpace")
        if isinstance(self.budget, bool) or not isinstance(self.budget, int) or self.budget < 1:
            raise ConfigError(f"StudyTuning.budget must be a positive integer, got {self.budget!r}")
        if not self.tuners:
            raise ConfigError("StudyTuning.tuners must name at least one tuner")


@dataclass(frozen=True)
class BenchmarkEntry:
    """One controller row of the benchmark.

    Attributes
    ----------
    name : str
        Row name in the report and in ``results.json`` (``fuzzy-fuzzy``, ``lqr``,
        ``fuzzy-fuzzy/it2-km``, ``learned``).
    controller : str
        The controller name simulated (a registered controller family's).
    published : callable, optional
        ``published() -> spec``: the published gains, evaluated as ``gains = "published"``
        (the paper's controllers); ``None`` for rows without.
    tuning : StudyTuning or object, optional
        How the tuned gains are found. A :class:`StudyTuning`, or any object with a
        method ``tune(context) -> spec`` (run in the benchmark's process; ``context`` is a
        :class:`flexjoint.benchmark.TuningContext`), e.g. training a learned policy.
        ``None``: the row has no tuned gains.
    default : callable, optional
        ``default() -> spec``: the gains the row keeps when no tuner found any (default:
        ``published``).
    paper : bool
        One of the paper's controllers (the commentary compares the others with them).
    available : callable
        ``available() -> None`` when the row can run here, else the reason it is skipped
        (e.g. ``"needs pip install 'flexjoint[rl]'"``).
    """

    name: str
    controller: str
    published: Callable[[], Any] | None = None
    tuning: Any = None
    default: Callable[[], Any] | None = None
    paper: bool = False
    available: Callable[[], str | None] = field(default=lambda: None, compare=False)

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name or any(c.isspace() for c in self.name):
            raise ConfigError(f"benchmark entry names are non-empty words, got {self.name!r}")
        if self.published is None and self.tuning is None:
            raise ConfigError(f"benchmark entry {self.name!r} has neither published gains nor a tuning")

    def fallback(self) -> Any:
        """The gains kept when no tuner found any (``default``, else ``published``), or ``None``."""
        make = self.default or self.published
        return None if make is None else make()


_REGISTERED: dict[str, BenchmarkEntry] = {}


def register_entry(entry: BenchmarkEntry, *, replace: bool = False) -> BenchmarkEntry:
    """Add a row to the benchmark (after the paper's and the controller families' rows).

    Raises
    ------
    ConfigError
        If a row of that name exists (unless ``replace``).
    """
    if not isinstance(entry, BenchmarkEntry):
        raise ConfigError(f"register_entry needs a BenchmarkEntry, got {type(entry).__name__}")
    builtin = {e.name for e in _builtin_entries()}
    if not replace and (entry.name in _REGISTERED or entry.name in builtin):
        raise ConfigError(f"a benchmark entry named {entry.name!r} exists; pass replace=True to replace it")
    _REGISTERED[entry.name] = entry
    return entry


def _paper_entries() -> list[BenchmarkEntry]:
    from ..controllers import CONTROLLERS, paper_preset
    from ..tuning.space import default_space, flr_space

    def preset(name: str) -> Callable[[], Any]:
        return lambda: paper_preset(name)

    def stage2(name: str) -> Callable[[Mapping[str, Any]], Any]:
        return lambda tuned: flr_space(name, tuned["pd-pd"])

    def box(name: str) -> Callable[[Mapping[str, Any]], Any]:
        return lambda tuned: default_space(name)

    rows: dict[str, BenchmarkEntry] = {
        "single-pd": BenchmarkEntry("single-pd", "single-pd", preset("single-pd"),
                                    StudyTuning(box("single-pd"), budget=1), paper=True),
        "pd-pd": BenchmarkEntry("pd-pd", "pd-pd", preset("pd-pd"), StudyTuning(box("pd-pd"), budget=1),
                                paper=True),
    }
    for name in ("fuzzy-fuzzy", "fuzzy-pd", "pd-fuzzy"):
        rows[name] = BenchmarkEntry(name, name, preset(name),
                                    StudyTuning(stage2(name), after=("pd-pd",), budget=1), paper=True)
    return [rows[n] for n in CONTROLLERS]


def _family_entry(name: str) -> BenchmarkEntry:
    """A row for a controller of another family: tuned in its default box, its defaults otherwise."""
    from ..controllers import load_gains
    from ..tuning.space import default_space

    return BenchmarkEntry(
        name=name, controller=name, published=None,
        tuning=StudyTuning(lambda tuned: default_space(name), budget=2),
        default=lambda: load_gains("paper", name),
    )


@dataclass(frozen=True)
class _PackagedPolicy:
    """The ``learned`` row's "tuning": the policy trained by ``benchmarks/bench_rl.py`` (shipped)."""

    description = "not tuned here: the PPO policy shipped with flexjoint (trained by benchmarks/bench_rl.py)"

    def tune(self, context: Any) -> Any:
        from ..rl.law import LearnedSpec

        return LearnedSpec.packaged()


def _learned_entry() -> BenchmarkEntry:
    """The learned controller (PPO, trained on the nominal step with the uniform disturbance)."""
    from ..rl.law import LearnedSpec

    return BenchmarkEntry(name="learned", controller="learned", tuning=_PackagedPolicy(),
                          default=LearnedSpec.packaged)


def _builtin_entries() -> list[BenchmarkEntry]:
    from ..controllers import CONTROLLERS
    from ..families import controller_family, controller_names

    rows = _paper_entries()
    # Other families with a declared tuning box (the classical baselines); user laws have none.
    rows += [_family_entry(n) for n in controller_names()
             if n not in CONTROLLERS and controller_family(n).search_bounds]
    if "learned" in controller_names():
        rows.append(_learned_entry())
    return rows


def benchmark_entries() -> tuple[BenchmarkEntry, ...]:
    """Every benchmark row, in report order (see the module notes)."""
    rows = {e.name: e for e in _builtin_entries()}
    rows.update(_REGISTERED)
    order = [e.name for e in _builtin_entries()] + [n for n in _REGISTERED if n not in
                                                      {e.name for e in _builtin_entries()}]
    return tuple(rows[n] for n in order)


def it2_entries(
    type_reductions: tuple[str, ...] = ("km",), *, blur: float | None = None, height: float | None = None,
) -> list[BenchmarkEntry]:
    """Interval type-2 rows of the three fuzzy controllers, one per type reduction.

    Parameters
    ----------
    type_reductions : tuple of {"km", "nt"}
        Rows ``<controller>/it2-<tr>`` for each.
    blur, height : float, optional
        Hold the footprint's ``β`` / ``h`` at this value in tuning and in the published
        gains; otherwise they are tuned with the FLR bounds (:func:`flexjoint.tuning.space.with_footprint`)
        and the published gains take the defaults (docs/type2.md).
    """
    from ..controllers import paper_preset
    from ..fuzzy_it2 import DEFAULT_BLUR, DEFAULT_HEIGHT, Footprint
    from ..tuning.space import flr_space, with_footprint

    def published(name: str, tr: str) -> Callable[[], Any]:
        fou = Footprint.of(DEFAULT_BLUR if blur is None else blur, DEFAULT_HEIGHT if height is None else height, tr)
        return lambda: paper_preset(name).with_footprint(fou)

    def stage2(name: str, tr: str) -> Callable[[Mapping[str, Any]], Any]:
        return lambda tuned: with_footprint(flr_space(name, tuned["pd-pd"]), tr, blur=blur, height=height)

    return [BenchmarkEntry(f"{name}/it2-{tr}", name, published(name, tr),
                           StudyTuning(stage2(name, tr), after=("pd-pd",), budget=1))
            for tr in type_reductions for name in ("fuzzy-fuzzy", "fuzzy-pd", "pd-fuzzy")]
