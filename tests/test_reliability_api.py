"""Reliability of the Python API: bad input, numerical edge cases, properties.

* A data-driven corpus of bad input: each case raises a documented exception type
  (:class:`~flexjoint.errors.ParameterError`, :class:`~flexjoint.errors.ConfigError`,
  :class:`~flexjoint.errors.StudyError`, all :class:`~flexjoint.errors.FlexjointError`)
  with a message naming the problem.
* Numerical edge cases (gains at the tuning-box corners, zero, huge; references far
  outside the FLR domains; divergence in the first control step) give results.
* Hypothesis properties: random valid configurations never crash the simulator;
  fuzzy-engine invariants; gains files round-trip bit for bit.
* Untrusted files: the package never evaluates or unpickles data.

See ``docs/reliability.md`` for the list of promises.
"""

from __future__ import annotations

import ast
import itertools
import json
import math
import os
import pickle
import sqlite3
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from flexjoint import (
    CONTROLLERS,
    GAIN_FIELDS,
    ControllerSpec,
    Disturbance,
    FLRBounds,
    PlantParams,
    Reference,
    SimConfig,
    load_gains,
    paper_preset,
    simulate,
    simulate_batch,
)
from flexjoint.analysis import analyze, analyze_to_json
from flexjoint.cli import strict_json
from flexjoint.disturbances import DISTURBANCES
from flexjoint.errors import ConfigError, FlexjointError, ParameterError, StudyError
from flexjoint.fuzzy import DE_DOMAIN, E_DOMAIN, flr, membership
from flexjoint.references import REFERENCES

SRC = Path(__file__).resolve().parents[1] / "src" / "flexjoint"
PD = paper_preset("pd-pd")
FF = paper_preset("fuzzy-fuzzy")
PDPD_TOML = "kp1 = 1.0\nkd1 = 2.0\nkp2 = 3.0\nkd2 = 4.0\n"
FLR_TOML = "[flr1]\nkp = [1.0, -1.0]\nkd = [0.5, -0.5]\n[flr2]\nkp = [2.0, -2.0]\nkd = [0.1, -0.1]\n"
#: The tuning box of docs/method.md §5 (stage 1 and single PD) and the default FLR-bound box.
KP_BOX, KD_BOX = (0.0, 150.0), (0.0, 30.0)
FLR_KP_L, FLR_KP_U, FLR_KD_L, FLR_KD_U = (0.1, 20.0), (-20.0, -0.1), (0.1, 5.0), (-5.0, -0.1)


def all_gains(value: float) -> dict[str, float]:
    return dict.fromkeys(GAIN_FIELDS, value)


def assert_sane(res: Any) -> None:
    """Every episode: finite non-negative cost, or diverged with cost +inf."""
    for b in range(len(res)):
        if res.diverged[b]:
            assert res.cost[b] == math.inf
        else:
            assert math.isfinite(res.cost[b]) and res.cost[b] >= 0.0
    assert np.all(np.isfinite(res.final_state))


# ============================================================ bad-input corpus (API)

def _tuning() -> Any:
    import flexjoint.tuning

    return flexjoint.tuning


def _study(path: Path | None, **kwargs: Any) -> Any:
    t = _tuning()
    with t.Study(path, t.default_space("pd-pd"), **kwargs) as st:
        return st


def _gains_file(tmp: Path, text: str | bytes) -> Path:
    p = tmp / "gains.toml"
    if isinstance(text, bytes):
        p.write_bytes(text)
    else:
        p.write_text(text, encoding="utf-8")
    return p


#: (id, call(tmp_path), exception type, substring of the message)
API_BAD: list[tuple[str, Callable[[Path], Any], type[Exception], str]] = [
    # names
    ("unknown-controller-spec", lambda t: ControllerSpec("pid"), ConfigError, "unknown controller 'pid'"),
    ("unknown-controller-load", lambda t: load_gains("paper", "mpc"), ConfigError, "choose one of"),
    ("unknown-reference", lambda t: simulate(PD, reference="triangle"), ConfigError, "unknown reference"),
    ("unknown-disturbance", lambda t: simulate(PD, disturbance="gauss"), ConfigError, "unknown disturbance"),
    ("unknown-integrator", lambda t: SimConfig(integrator="rk45"), ConfigError, "unknown integrator"),
    ("unknown-redraw", lambda t: Disturbance("uniform", redraw="never"), ConfigError, "redraw"),
    # physical parameters
    ("plant-nan", lambda t: PlantParams(k=math.nan), ParameterError, "plant k must be finite"),
    ("plant-inf", lambda t: PlantParams(I_l=math.inf), ParameterError, "plant I_l must be finite"),
    ("plant-negative", lambda t: PlantParams(m=-1.0), ParameterError, "plant m must be positive"),
    ("plant-zero-inertia", lambda t: PlantParams(I_m=0.0), ParameterError, "plant I_m must be positive"),
    ("plant-negative-friction", lambda t: PlantParams(mu=-0.1), ParameterError, "non-negative"),
    ("plant-string", lambda t: PlantParams(l="0.4"), ParameterError, "must be a number"),
    ("plant-bool", lambda t: PlantParams(g=True), ParameterError, "must be a number"),
    ("plant-unknown-key", lambda t: PlantParams.from_mapping({"mass": 1.0}), ConfigError, "'mass'"),
    ("plant-array-negative", lambda t: simulate_batch(PD, plant=[[9.8, 1, 1, 1, 1, -5, 0]]), ParameterError,
     "plant k"),
    ("reference-nan", lambda t: Reference("sine", amplitude=math.nan), ParameterError, "amplitude"),
    ("reference-zero-period", lambda t: Reference("square", period=0.0), ParameterError, "period"),
    ("disturbance-inf", lambda t: Disturbance("uniform", amplitude=math.inf), ParameterError, "amplitude"),
    ("disturbance-zero-width", lambda t: Disturbance("pulse", width=0.0), ParameterError, "width"),
    # time grid
    ("dt-zero", lambda t: SimConfig(dt=0.0), ParameterError, "dt must be positive"),
    ("dt-negative", lambda t: SimConfig(dt=-0.005), ParameterError, "dt"),
    ("dt-not-divisor", lambda t: SimConfig(dt=0.003), ParameterError, "whole number"),
    ("duration-nan", lambda t: SimConfig(duration=math.nan), ParameterError, "duration"),
    ("divergence-limit-inf", lambda t: SimConfig(divergence_limit=math.inf), ParameterError, "divergence_limit"),
    ("flr-domain-reversed", lambda t: SimConfig(e_domain=(1.0, -1.0)), ParameterError, "lower < upper"),
    # gains
    ("gain-nan", lambda t: ControllerSpec("pd-pd", 1.0, 1.0, 1.0, math.nan), ParameterError, "kd2"),
    ("gain-missing", lambda t: ControllerSpec("pd-pd", kp1=1.0), ConfigError, "needs kd1, kp2, kd2"),
    ("flr-pair-length", lambda t: FLRBounds(kp=(1.0, 2.0, 3.0), kd=(1.0, 2.0)), ConfigError, "pair"),
    ("flat-unknown-name", lambda t: PD.with_flat(kp3=1.0), ConfigError, "'kp3'"),
    ("batch-gains-inf", lambda t: simulate_batch("pd-pd", [math.inf] * 14), ParameterError, "finite"),
    ("batch-gains-shape", lambda t: simulate_batch("pd-pd", [1.0] * 13), ParameterError, "shape"),
    ("batch-sizes", lambda t: simulate_batch(PD, seeds=[1, 2], x0=np.zeros((3, 4))), ParameterError,
     "incompatible"),
    # seeds and initial states
    ("seed-negative", lambda t: simulate_batch(PD, seeds=[3, -1]), ParameterError, "[0, 2**63 - 1]"),
    ("seed-too-large", lambda t: simulate(PD, seed=2**63), ParameterError, "[0, 2**63 - 1]"),
    ("seed-fraction", lambda t: simulate_batch(PD, seeds=0.5), ParameterError, "integers"),
    ("seed-bool", lambda t: simulate(PD, seed=True), ParameterError, "seed"),
    ("x0-nan", lambda t: simulate(PD, x0=[0.0, 0.0, math.nan, 0.0]), ParameterError, "x0 must be finite"),
    ("x0-shape", lambda t: simulate(PD, x0=[0.0, 0.0, 0.0]), ParameterError, "x0 must have shape"),
    # gains files
    ("file-missing", lambda t: load_gains(t / "nope.toml", "pd-pd"), ConfigError, "not found"),
    ("file-is-directory", lambda t: load_gains(t, "pd-pd"), ConfigError, "is a directory"),
    ("file-under-a-file", lambda t: load_gains(_gains_file(t, PDPD_TOML) / "x.toml", "pd-pd"), ConfigError,
     "cannot read gains file"),
    ("file-not-utf8", lambda t: load_gains(_gains_file(t, PDPD_TOML.encode("utf-16")), "pd-pd"), ConfigError,
     "not UTF-8"),
    ("file-malformed", lambda t: load_gains(_gains_file(t, "kp1 = [1\n"), "pd-pd"), ConfigError,
     "not valid TOML"),
    ("file-duplicate-key", lambda t: load_gains(_gains_file(t, PDPD_TOML + "kp1 = 2.0\n"), "pd-pd"), ConfigError,
     "not valid TOML"),
    ("file-unknown-key", lambda t: load_gains(_gains_file(t, PDPD_TOML + "ki = 1.0\n"), "pd-pd"), ConfigError,
     "unknown key(s) 'ki'"),
    ("file-unknown-flr-key", lambda t: load_gains(
        _gains_file(t, PDPD_TOML + FLR_TOML.replace("[flr2]", "ki = [1, 2]\n[flr2]")), "fuzzy-fuzzy"),
     ConfigError, "'ki'"),
    ("file-missing-flr", lambda t: load_gains(_gains_file(t, PDPD_TOML), "fuzzy-pd"), ConfigError, "flr1"),
    ("file-flr-scalar", lambda t: load_gains(_gains_file(t, PDPD_TOML + "flr1 = 3\n"), "fuzzy-pd"), ConfigError,
     "flr1"),
    ("file-huge-float", lambda t: load_gains(_gains_file(t, PDPD_TOML.replace("1.0", "1e400", 1)), "pd-pd"),
     ConfigError, "finite"),
    ("file-date", lambda t: load_gains(_gains_file(t, PDPD_TOML.replace("1.0", "1979-05-27", 1)), "pd-pd"),
     ConfigError, "must be a number"),
    ("file-pickle", lambda t: load_gains(_gains_file(t, pickle.dumps({"kp1": 1.0})), "pd-pd"), ConfigError,
     "gains file"),
    # analysis
    ("analyze-set-point-nan", lambda t: analyze(PD, set_point=math.nan), ParameterError, "set_point"),
    ("analyze-plant-type", lambda t: analyze(PD, plant="paper"), ConfigError, "PlantParams"),
    ("analyze-L-negative", lambda t: analyze(PD, L=(-1.0, 0.0, 0.0, 0.0)), ParameterError, "non-negative"),
    ("analyze-single-pd-kp0", lambda t: analyze(ControllerSpec("single-pd", kp=0.0, kd=1.0)), ParameterError,
     "kp > 0"),
    ("analyze-not-a-spec", lambda t: analyze("pd-pd"), ConfigError, "ControllerSpec"),
    # tuning studies
    ("study-unknown-tuner", lambda t: _study(None, tuner="grid"), ConfigError, "unknown tuner 'grid'"),
    ("study-not-a-space", lambda t: _tuning().Study(None, "pd-pd"), ConfigError, "SearchSpace"),
    ("study-budget-zero", lambda t: _study(None, budget=0), ParameterError, "budget must be a positive integer"),
    ("study-budget-fraction", lambda t: _study(None, budget=2.5), ParameterError, "budget"),
    ("study-budget-huge", lambda t: _study(None, budget=10**20), ParameterError, "budget must be at most"),
    ("study-repeats-huge", lambda t: _study(None, repeats=10**6), ParameterError, "repeats must be at most"),
    ("study-seed-negative", lambda t: _study(None, seed=-1), ParameterError, "[0, 2**63 - 1]"),
    ("study-noise", lambda t: _study(None, noise="pink"), ConfigError, "unknown noise mode"),
    ("study-path-directory", lambda t: _study(t), StudyError, "is a directory"),
    ("study-not-sqlite", lambda t: _study(_gains_file(t, PDPD_TOML)), StudyError, "not a flexjoint study"),
    ("space-unknown-controller", lambda t: _tuning().default_space("mpc"), ConfigError, "unknown controller"),
    ("space-reversed-bounds", lambda t: _tuning().default_space("pd-pd").with_bounds({"kp1": (5.0, 1.0)}),
     ConfigError, "lower < upper"),
    ("load-study-missing", lambda t: _tuning().load_study(t / "none.db"), StudyError, "not found"),
    ("load-study-not-sqlite", lambda t: _tuning().load_study(_gains_file(t, PDPD_TOML)), StudyError,
     "not a flexjoint study"),
    # found by this corpus and fixed since: overflowing integers, tables for pairs, non-numeric x0,
    # seeds beyond 64 bits, NUL in a path, time grids with astronomically many steps
    ("file-huge-integer",
     lambda t: load_gains(_gains_file(t, PDPD_TOML.replace("1.0", "1" + "0" * 400, 1)), "pd-pd"),
     ConfigError, "kp1"),
    ("plant-huge-integer", lambda t: PlantParams(k=10**400), ParameterError, "plant k"),
    ("file-flr-table-pair",
     lambda t: load_gains(_gains_file(t, PDPD_TOML + "[flr1]\nkd = [1.0, 2.0]\nkp = {l = 1.0, u = 2.0}\n"),
                          "fuzzy-pd"),
     ConfigError, "pair"),
    ("x0-strings", lambda t: simulate(PD, x0=["a", "b", "c", "d"]), ParameterError, "x0"),
    ("seed-beyond-uint64", lambda t: simulate(PD, seed=2**70), ParameterError, "[0, 2**63 - 1]"),
    ("gains-path-nul", lambda t: load_gains("gains\x00.toml", "pd-pd"), ConfigError, "gains file"),
    ("grid-too-many-steps", lambda t: simulate(PD, config=SimConfig(dt=1e-300)), ParameterError, "dt"),
    # audit of silent no-ops, bare TypeErrors and messages without a fix
    ("run-study-path-not-a-path", lambda t: _tuning().run_study(_tuning().default_space("pd-pd"), 5),
     ConfigError, "study path must be a file path (str or pathlib.Path) or None"),
    ("study-path-bytes", lambda t: _study(b"s.db"), ConfigError, "study path must be a file path"),
    ("study-path-nul", lambda t: _study(str(t / "s\x00.db")), ConfigError, "NUL byte"),
    ("study-tuner-options-list", lambda t: _study(None, tuner_options=[1]), ConfigError,
     "tuner_options must be a mapping of option names (str) to values"),
    ("study-tuner-options-int-key", lambda t: _study(None, tuner_options={1: 2.0}), ConfigError,
     "tuner_options must be a mapping"),
    ("study-empty-file", lambda t: _study(_empty_file(t)), StudyError,
     "exists but is empty, not a flexjoint study; delete it or choose another --study path"),
    ("study-lock-is-a-link", lambda t: _study(_lock_link(t)), StudyError,
     "is a symbolic link (flexjoint does not follow it); remove it"),
    ("study-lock-is-a-directory", lambda t: _study(_lock_dir(t)), StudyError, "remove it or choose"),
    ("study-dangling-link", lambda t: _study(_dangling_link(t)), StudyError,
     "symbolic link to a missing file"),
    ("flr-bounds-inf", lambda t: FLRBounds(kp=(1.0, math.inf), kd=(1.0, 2.0)), ParameterError,
     "FLR bound kp[1] must be finite, got inf; give kp as two finite numbers [l, u]"),
    ("spec-flr2-inf", lambda t: ControllerSpec("fuzzy-fuzzy", 1.0, 1.0, 1.0, 1.0,
                                               flr1={"kp": [1.0, -1.0], "kd": [1.0, -1.0]},
                                               flr2={"kp": [1.0, -1.0], "kd": [math.nan, -1.0]}),
     ParameterError, "flr2 bound kd[0] must be finite, got nan; give kd in [flr2] as two finite numbers"),
    ("file-flr1-inf", lambda t: load_gains(_gains_file(t, PDPD_TOML + FLR_TOML.replace("[1.0, -1.0]", "[1.0, inf]")),
                                           "fuzzy-fuzzy"),
     ConfigError, "flr1 bound kp[1] must be finite"),
    ("flat-flr-inf", lambda t: FF.with_flat(flr2_kp_u=math.inf), ParameterError, "flr2 bound kp[1]"),
]


def _empty_file(tmp: Path) -> Path:
    p = tmp / "empty.db"
    p.write_bytes(b"")
    return p


def _lock_link(tmp: Path) -> Path:
    victim = tmp / "victim.txt"
    victim.write_text("keep me\n", encoding="utf-8")
    (tmp / "s.db.lock").symlink_to(victim)
    return tmp / "s.db"


def _lock_dir(tmp: Path) -> Path:
    (tmp / "s.db.lock").mkdir()
    return tmp / "s.db"


def _dangling_link(tmp: Path) -> Path:
    (tmp / "s.db").symlink_to(tmp / "nowhere.db")
    return tmp / "s.db"

def _ids(cases: list[tuple[Any, ...]]) -> list[str]:
    return [c[0] for c in cases]


@pytest.mark.parametrize(("case", "call", "exc", "needle"), API_BAD, ids=_ids(API_BAD))
def test_api_bad_input_raises_documented_error(
    case: str, call: Callable[[Path], Any], exc: type[Exception], needle: str, tmp_path: Path
) -> None:
    with pytest.raises(exc) as info:
        call(tmp_path)
    assert isinstance(info.value, FlexjointError)
    msg = str(info.value)
    assert needle in msg, msg
    assert "\n" not in msg.strip()


def _listing(root: Path) -> dict[str, Any]:
    """Everything under ``root``: bytes of files, targets of links, ``None`` for directories."""
    out: dict[str, Any] = {}
    for p in sorted(root.rglob("*")):
        out[str(p.relative_to(root))] = (f"-> {os.readlink(p)}" if p.is_symlink()
                                         else None if p.is_dir() else p.read_bytes())
    return out


@pytest.mark.parametrize("setup", [_empty_file, _lock_link, _lock_dir, _dangling_link],
                         ids=["empty-file", "lock-link", "lock-directory", "dangling-link"])
def test_refused_study_paths_write_nothing(setup: Callable[[Path], Path], tmp_path: Path) -> None:
    """An empty study file, a lock file that is a link or a directory, a dangling study link:
    refused before anything is written, so no study, lock or journal appears and no
    target is truncated."""
    path = setup(tmp_path)
    before = _listing(tmp_path)
    with pytest.raises(StudyError):
        _study(path, tuner="random", budget=2)
    assert _listing(tmp_path) == before


def test_error_hierarchy_is_documented() -> None:
    for cls in (ParameterError, ConfigError):
        assert issubclass(cls, FlexjointError) and issubclass(cls, ValueError)
    assert issubclass(StudyError, FlexjointError)


# ============================================================ numerical edge cases

@pytest.mark.parametrize("name", CONTROLLERS)
def test_gains_at_the_box_corners_give_results(name: str) -> None:
    """Every corner of the tuning box (gains and FLR bounds) simulates; cost finite or inf."""
    if name == "single-pd":
        corners = [ControllerSpec(name, kp=kp, kd=kd) for kp, kd in itertools.product(KP_BOX, KD_BOX)]
    else:
        base = list(itertools.product(KP_BOX, KD_BOX, KP_BOX, KD_BOX))
        flr_corners = list(itertools.product(FLR_KP_L, FLR_KP_U, FLR_KD_L, FLR_KD_U))
        corners = []
        for i, (kp1, kd1, kp2, kd2) in enumerate(base):
            b = flr_corners[i % len(flr_corners)]
            f = FLRBounds(kp=(b[0], b[1]), kd=(b[2], b[3]))
            g = FLRBounds(kp=(b[1], b[0]), kd=(b[3], b[2]))
            corners.append(ControllerSpec(name, kp1, kd1, kp2, kd2, flr1=f, flr2=g))
    for dist in ("none", "uniform"):
        res = simulate_batch(corners, disturbance=dist, seeds=np.arange(len(corners)))
        assert_sane(res)


@pytest.mark.parametrize("name", CONTROLLERS)
@pytest.mark.parametrize("value", [0.0, 1e6, 1e12, 1e100, 1e300, -1e300])
def test_zero_and_huge_gains_give_results(name: str, value: float) -> None:
    spec = ControllerSpec.from_flat(name, all_gains(value))
    res = simulate_batch(spec, record=True)
    assert_sane(res)
    traj = res.trajectory(0)
    json.dumps(traj.to_dict(), allow_nan=False)  # exports stay strict JSON
    if value == 0.0:
        assert not traj.diverged  # no torque: the link hangs, the spring does not blow up


@pytest.mark.parametrize("name", CONTROLLERS)
@pytest.mark.parametrize(
    "reference",
    [Reference("step", amplitude=50.0), Reference("step", amplitude=-1e4), Reference("sine", amplitude=1e3),
     Reference("square", amplitude=1e5, period=0.5, low=-1e5), Reference("sine", amplitude=1.0, omega=1e4),
     Reference("step", amplitude=1e300)],
    ids=["step50", "step-1e4", "sine1e3", "square1e5", "sine-fast", "step1e300"],
)
def test_reference_far_outside_the_flr_domains(name: str, reference: Reference) -> None:
    res = simulate_batch(paper_preset(name), reference=reference, disturbance="uniform", seeds=[0, 1])
    assert_sane(res)


@pytest.mark.parametrize("name", CONTROLLERS)
def test_divergence_in_the_first_control_step(name: str, tmp_path: Path) -> None:
    spec = ControllerSpec.from_flat(name, {**paper_preset(name).flat(), "kp1": 1e12, "kp": 1e12})
    traj = simulate(spec)
    assert traj.diverged and traj.cost == math.inf
    assert traj.t_control.size == 1
    # a start already outside the divergence box: stops at once, exports work
    far = simulate(paper_preset(name), x0=[2e6, 0.0, 0.0, 0.0])
    assert far.diverged and far.states.shape == (1, 4)
    for tr in (traj, far):
        tr.to_json(tmp_path / "run.json")
        tr.to_csv(tmp_path / "t.csv")
        tr.states_to_csv(tmp_path / "s.csv")
        assert "DIVERGED" in tr.summary()
        json.loads((tmp_path / "run.json").read_text())


@pytest.mark.parametrize(
    "plant",
    [PlantParams(g=0.0, mu=0.0), PlantParams(I_m=1e-9), PlantParams(k=1e9), PlantParams(I_l=1e6, m=1e-6),
     PlantParams(k=1e-9)],
    ids=["no-gravity-no-friction", "tiny-motor-inertia", "stiff", "heavy-link", "floppy"],
)
def test_extreme_plants_give_results(plant: PlantParams) -> None:
    specs = [paper_preset(n) for n in CONTROLLERS]
    assert_sane(simulate_batch(specs, plant=plant))
    assert_sane(simulate_batch(specs, plant=plant, config=SimConfig(integrator="rk4")))


def _analysis_json(spec: ControllerSpec) -> dict[str, Any]:
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no overflow warnings either
        out = analyze_to_json(analyze(spec))
    json.loads(strict_json(out))
    return out


@pytest.mark.parametrize(
    "gains", list(itertools.product(KP_BOX, KD_BOX, KP_BOX, KD_BOX)), ids=lambda g: "-".join(map(str, g))
)
def test_analysis_at_the_box_corners(gains: tuple[float, ...]) -> None:
    out = _analysis_json(ControllerSpec("pd-pd", *gains))
    assert out["spectral_radius_euler"] is not None


@pytest.mark.parametrize("value", [0.0, 1e6, 1e12])
@pytest.mark.parametrize("name", [n for n in CONTROLLERS if n != "single-pd"])
def test_analysis_zero_and_large_gains(name: str, value: float) -> None:
    _analysis_json(ControllerSpec.from_flat(name, all_gains(value)))


@pytest.mark.filterwarnings("ignore::RuntimeWarning")
@pytest.mark.parametrize(
    "spec",
    [ControllerSpec("pd-pd", 1e200, 1e200, 1e200, 1e200),
     ControllerSpec("pd-pd", 1.0, 1.0, 1.0, 1.0, flr1=FLRBounds(kp=(1e200, -1e200), kd=(1e200, -1e200)),
                    flr2=FLRBounds(kp=(1e200, -1e200), kd=(1e200, -1e200))),
     ControllerSpec("single-pd", kp=1e300, kd=1e300)],
    ids=["gains-1e200", "flr-bounds-1e200", "single-pd-1e300"],
)
def test_analysis_of_absurd_gains_gives_result_or_parameter_error(spec: ControllerSpec) -> None:
    """Far outside any physical range the analysis may overflow: a report or a ParameterError, never a crash."""
    try:
        report = analyze(spec)
    except ParameterError as exc:
        assert "\n" not in str(exc)
        return
    json.loads(strict_json(analyze_to_json(report)))


# ============================================================ property-based tests

def _logf(lo: float, hi: float) -> st.SearchStrategy[float]:
    return st.floats(math.log10(lo), math.log10(hi)).map(lambda e: float(10.0**e))


plants = st.builds(
    PlantParams,
    g=st.one_of(st.just(0.0), st.floats(0.0, 30.0)),
    m=_logf(1e-3, 1e2), l=_logf(1e-3, 10.0), I_l=_logf(1e-3, 1e2), I_m=_logf(1e-3, 1e2),
    k=_logf(1e-2, 1e5), mu=st.one_of(st.just(0.0), _logf(1e-4, 1e2)),
)
gain_value = st.one_of(
    st.floats(-200.0, 200.0, allow_nan=False),
    st.floats(-1e12, 1e12, allow_nan=False),
    st.sampled_from([0.0, -0.0, 150.0, 30.0, 1e-300]),
)
specs = st.builds(
    lambda name, vals: ControllerSpec.from_flat(name, dict(zip(GAIN_FIELDS, vals, strict=True))),
    st.sampled_from(CONTROLLERS), st.lists(gain_value, min_size=14, max_size=14),
)
references = st.builds(
    Reference, kind=st.sampled_from(REFERENCES), amplitude=st.floats(-50.0, 50.0),
    switch_time=st.floats(0.0, 20.0), omega=st.floats(0.0, 50.0), phase=st.floats(-7.0, 7.0),
    period=_logf(1e-3, 100.0), low=st.floats(-50.0, 50.0),
)
disturbances = st.builds(
    Disturbance, kind=st.sampled_from(DISTURBANCES), amplitude=st.floats(0.0, 1e3),
    amplitude2=st.one_of(st.none(), st.floats(0.0, 1e3)), redraw=st.sampled_from(("euler", "control")),
    t0=st.floats(-1.0, 20.0), width=_logf(1e-3, 10.0), frequency=st.floats(0.0, 100.0),
    phase=st.floats(-7.0, 7.0),
)
configs = st.builds(
    lambda spc, n, integ: SimConfig(dt=0.005, control_period=0.005 * spc, duration=0.005 * spc * n,
                                    integrator=integ),
    st.integers(1, 20), st.integers(1, 120), st.sampled_from(("euler", "rk4")),
)
x0s = st.lists(st.floats(-20.0, 20.0), min_size=4, max_size=4)
seeds = st.integers(0, 2**63 - 1)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(batch=st.lists(st.tuples(specs, plants, x0s, seeds), min_size=1, max_size=4),
       reference=references, disturbance=disturbances, config=configs)
def test_random_valid_configurations_never_crash(
    batch: list[Any], reference: Reference, disturbance: Disturbance, config: SimConfig
) -> None:
    spec_list = [b[0] for b in batch]
    res = simulate_batch(
        spec_list, plant=[b[1] for b in batch], x0=[b[2] for b in batch], seeds=[b[3] for b in batch],
        reference=reference, disturbance=disturbance, config=config, record=True,
    )
    assert len(res) == len(batch)
    assert_sane(res)
    limit = config.divergence_limit
    for b in range(len(res)):
        ns = int(res.n_states[b])
        assert 1 <= ns <= config.n_steps + 1
        assert np.all(np.isfinite(res.states[b, :ns]))  # type: ignore[index]
        assert np.max(np.abs(res.states[b, :ns])) <= max(limit, np.max(np.abs(batch[b][2])))  # type: ignore[index]
        if not res.diverged[b]:
            assert ns == config.n_steps + 1
        traj = res.trajectory(b)
        json.dumps(traj.to_dict(), allow_nan=False)


@settings(max_examples=30, deadline=None)
@given(spec=specs, seed=seeds, disturbance=disturbances)
def test_random_episode_is_reproducible(spec: ControllerSpec, seed: int, disturbance: Disturbance) -> None:
    a = simulate_batch(spec, seeds=seed, disturbance=disturbance, record=True, parallel=True)
    b = simulate_batch(spec, seeds=seed, disturbance=disturbance, record=True, parallel=False)
    assert a.cost.tobytes() == b.cost.tobytes()
    assert a.states.tobytes() == b.states.tobytes()  # type: ignore[union-attr]


finite_any = st.floats(allow_nan=False, allow_infinity=False)
fuzzy_input = st.one_of(st.floats(-1e6, 1e6), st.sampled_from([math.inf, -math.inf, 0.0, -0.0, 1e300]))
bound = st.floats(-1e6, 1e6)
domains = st.tuples(st.floats(-1e3, 1e3), _logf(1e-3, 1e3)).map(lambda t: (t[0], t[0] + t[1]))


@settings(max_examples=80, deadline=None)
@given(e=fuzzy_input, de=fuzzy_input, kp=st.tuples(bound, bound), kd=st.tuples(bound, bound),
       edom=domains, ddom=domains)
def test_fuzzy_output_is_a_convex_combination_for_any_input(
    e: float, de: float, kp: tuple[float, float], kd: tuple[float, float],
    edom: tuple[float, float], ddom: tuple[float, float],
) -> None:
    dkp, dkd = flr(e, de, kp, kd, edom, ddom)
    for out, (lo_b, hi_b) in ((float(dkp), kp), (float(dkd), kd)):
        lo, hi = min(lo_b, hi_b), max(lo_b, hi_b)
        tol = 1e-12 * max(1.0, abs(lo), abs(hi))
        assert math.isfinite(out) and lo - tol <= out <= hi + tol
    m = membership([e, de], edom)
    assert np.all(m >= 0) and np.all(m <= 1)
    np.testing.assert_allclose(m.sum(axis=-1), 1.0, rtol=0, atol=1e-12)
    assert np.all(np.count_nonzero(m, axis=-1) <= 2)


@settings(max_examples=60, deadline=None)
@given(e1=st.floats(-5.0, 5.0), e2=st.floats(-5.0, 5.0), de=st.floats(-8.0, 8.0),
       lo=st.floats(-100.0, 100.0), width=st.floats(0.0, 100.0))
def test_fuzzy_outputs_are_monotone_in_the_error(e1: float, e2: float, de: float, lo: float, width: float) -> None:
    """With ``l <= u`` the Δkp table rises and the Δkd table falls along e (and de)."""
    a, b = sorted((e1, e2))
    bounds = (lo, lo + width)
    kp_a, kd_a = flr(a, de, bounds, bounds)
    kp_b, kd_b = flr(b, de, bounds, bounds)
    tol = 1e-9 * (1.0 + abs(lo) + width)
    assert float(kp_a) <= float(kp_b) + tol
    assert float(kd_a) >= float(kd_b) - tol
    kp_c, kd_c = flr(de, a, bounds, bounds, DE_DOMAIN, E_DOMAIN)
    kp_d, kd_d = flr(de, b, bounds, bounds, DE_DOMAIN, E_DOMAIN)
    assert float(kp_c) <= float(kp_d) + tol and float(kd_c) >= float(kd_d) - tol


@settings(max_examples=60, deadline=None)
@given(e=st.floats(-10.0, 10.0), de=st.floats(-10.0, 10.0), kp=st.tuples(bound, bound),
       kd=st.tuples(bound, bound), scale=st.floats(-10.0, 10.0), shift=st.floats(-100.0, 100.0))
def test_fuzzy_output_is_affine_in_the_bounds(
    e: float, de: float, kp: tuple[float, float], kd: tuple[float, float], scale: float, shift: float
) -> None:
    def tr(p: tuple[float, float]) -> tuple[float, float]:
        return scale * p[0] + shift, scale * p[1] + shift

    dkp, dkd = flr(e, de, kp, kd)
    tkp, tkd = flr(e, de, tr(kp), tr(kd))
    tol = 1e-9 * (1.0 + abs(shift) + abs(scale) * 1e6)
    assert float(tkp) == pytest.approx(scale * float(dkp) + shift, abs=tol)
    assert float(tkd) == pytest.approx(scale * float(dkd) + shift, abs=tol)


@settings(max_examples=80, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(name=st.sampled_from(CONTROLLERS), vals=st.lists(finite_any, min_size=14, max_size=14),
       keep=st.lists(st.booleans(), min_size=3, max_size=3))
def test_gains_file_round_trip_is_exact(
    name: str, vals: list[float], keep: list[bool], tmp_path: Path
) -> None:
    """write → read → identical, for every finite float (subnormals, ±0, ±1.8e308)."""
    flat = dict(zip(GAIN_FIELDS, vals, strict=True))
    need = set(ControllerSpec.required_fields(name))
    # optionally drop the groups this controller does not need
    groups = {"flr1": [k for k in GAIN_FIELDS if k.startswith("flr1")],
              "flr2": [k for k in GAIN_FIELDS if k.startswith("flr2")], "single": ["kp", "kd"]}
    for drop, (group, keys) in zip(keep, groups.items(), strict=True):
        used = group in need or (group == "single" and name == "single-pd")
        if drop and not used:
            for k in keys:
                flat.pop(k)
    spec = ControllerSpec.from_flat(name, flat)
    path = tmp_path / "gains.toml"
    text = spec.to_toml()
    path.write_text(text, encoding="utf-8")
    back = load_gains(path, name)
    assert back == spec
    assert back.to_array().tobytes() == spec.to_array().tobytes()
    assert back.to_toml() == text  # a second write is byte-identical


@settings(max_examples=30, deadline=None)
@given(spec=specs, plant=plants)
def test_trajectory_json_round_trip(spec: ControllerSpec, plant: PlantParams) -> None:
    traj = simulate(spec, plant=plant, config=SimConfig(duration=0.5))
    data = json.loads(json.dumps(traj.to_dict(), allow_nan=False))
    back = ControllerSpec.from_mapping(data["controller"], data["gains"])
    # the trajectory records the gains the controller uses, bit for bit
    assert back == traj.controller and back.name == spec.name
    assert back.flat() == {k: v for k, v in spec.flat().items() if k in back.flat()}
    assert back.to_array().tobytes() == ControllerSpec.from_flat(spec.name, back.flat()).to_array().tobytes()
    assert PlantParams.from_mapping(data["plant"]) == plant
    assert Reference.from_mapping(data["reference"]) == traj.reference
    assert Disturbance.from_mapping(data["disturbance"]) == traj.disturbance


# ============================================================ damaged study files

@pytest.fixture(scope="module")
def small_study(tmp_path_factory: pytest.TempPathFactory) -> bytes:
    t = _tuning()
    path = tmp_path_factory.mktemp("study") / "s.db"
    t.run_study(t.default_space("pd-pd"), path, tuner="paper", seed=0, budget=4)
    return path.read_bytes()


def _open_damaged(tmp: Path, raw: bytes) -> tuple[str, Exception | None]:
    """Write ``raw`` as a study file; return (integrity_check result, error from opening it)."""
    path = tmp / "damaged.db"
    for p in tmp.glob("damaged.db*"):
        p.unlink()
    path.write_bytes(raw)
    conn = sqlite3.connect(path.as_uri() + "?mode=ro", uri=True)
    try:
        check = str(conn.execute("PRAGMA quick_check").fetchone()[0])
    except sqlite3.DatabaseError as exc:
        check = f"error: {exc}"
    finally:
        conn.close()
    try:
        t = _tuning()
        with t.Study(path, t.default_space("pd-pd"), tuner="paper", seed=0, budget=4):
            pass
    except Exception as exc:  # inspected by the caller
        return check, exc
    return check, None


def _page_size(raw: bytes) -> int:
    size = int.from_bytes(raw[16:18], "big")
    return 65536 if size == 1 else size


def test_damaged_study_pages_give_study_errors(small_study: bytes, tmp_path: Path) -> None:
    """Overwrite each page in turn: opening gives a StudyError or a healthy study, never another error."""
    page = _page_size(small_study)
    for n in range(len(small_study) // page):
        raw = bytearray(small_study)
        raw[n * page:(n + 1) * page] = bytes(range(256)) * (page // 256)
        _check, exc = _open_damaged(tmp_path, bytes(raw))
        assert exc is None or isinstance(exc, StudyError), (n, repr(exc))


def test_every_corrupt_study_is_refused(small_study: bytes, tmp_path: Path) -> None:
    """Damage anywhere, even in a page the loader would not read, is refused (SQLite's quick_check)."""
    page = _page_size(small_study)
    accepted = []
    for n in range(1, len(small_study) // page):
        raw = bytearray(small_study)
        raw[n * page:(n + 1) * page] = bytes(range(256)) * (page // 256)
        check, exc = _open_damaged(tmp_path, bytes(raw))
        if check != "ok" and exc is None:
            accepted.append(n + 1)
    assert accepted == [], f"corrupt pages accepted: {accepted}"


# ============================================================ untrusted files

_FORBIDDEN_CALLS = {"eval", "exec", "compile", "__import__", "input"}
_FORBIDDEN_MODULES = {"pickle", "cPickle", "dill", "cloudpickle", "marshal", "shelve", "yaml", "joblib"}
_FORBIDDEN_ATTRS = {"sympify", "parse_expr", "literal_eval"}


def _source_files() -> list[Path]:
    files = sorted(SRC.rglob("*.py"))
    assert files
    return files


def test_package_never_evaluates_or_unpickles_data() -> None:
    """No eval/exec/pickle/YAML anywhere in the package: files are parsed as data only."""
    problems = []
    for path in _source_files():
        tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
        for node in ast.walk(tree):
            if isinstance(node, ast.Call):
                f = node.func
                if isinstance(f, ast.Name) and f.id in _FORBIDDEN_CALLS:
                    problems.append(f"{path.name}:{node.lineno} {f.id}()")
                if isinstance(f, ast.Attribute) and f.attr in _FORBIDDEN_ATTRS:
                    problems.append(f"{path.name}:{node.lineno} .{f.attr}()")
                if isinstance(f, ast.Attribute) and f.attr == "load" and any(
                    kw.arg == "allow_pickle" and not (isinstance(kw.value, ast.Constant) and kw.value.value is False)
                    for kw in node.keywords
                ):
                    problems.append(f"{path.name}:{node.lineno} load(allow_pickle=...)")
            if isinstance(node, ast.Import):
                problems += [f"{path.name}:{node.lineno} import {a.name}" for a in node.names
                             if a.name.split(".")[0] in _FORBIDDEN_MODULES]
            if isinstance(node, ast.ImportFrom) and node.module and node.module.split(".")[0] in _FORBIDDEN_MODULES:
                problems.append(f"{path.name}:{node.lineno} from {node.module} import")
    assert problems == []


def test_code_in_a_gains_file_is_not_run(tmp_path: Path) -> None:
    marker = tmp_path / "PWNED"
    payload = f"__import__('pathlib').Path({str(marker)!r}).touch()"
    text = PDPD_TOML.replace("kp1 = 1.0", f"kp1 = {json.dumps(payload)}")
    with pytest.raises(ConfigError, match="must be a number"):
        load_gains(_gains_file(tmp_path, text), "pd-pd")

    class Evil:
        def __reduce__(self) -> tuple[Any, ...]:
            return (Path.touch, (marker,))

    with pytest.raises(ConfigError):
        load_gains(_gains_file(tmp_path, pickle.dumps(Evil())), "pd-pd")
    assert not marker.exists()


def test_gains_file_cannot_include_other_files(tmp_path: Path) -> None:
    secret = tmp_path / "secret.toml"
    secret.write_text("kp1 = 9.0\n", encoding="utf-8")
    for key in ("include", "import", "base", "extends"):
        with pytest.raises(ConfigError, match=f"'{key}'"):
            load_gains(_gains_file(tmp_path, PDPD_TOML + f"{key} = {str(secret)!r}\n"), "pd-pd")
