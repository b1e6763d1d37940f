"""Interval type-2 regulators in the compiled kernel, the gains files, the CLI and the tuning spaces.

The oracle for whole episodes is a plain-Python loop written again here from docs/type2.md
and docs/method.md: IT2 memberships in physical units, all 25 rules unmerged, Karnik–Mendel
by enumerating the switch points with direct sums, Nie–Tan by its formula, the cascade law
and forward Euler in floats. Nothing of ``flexjoint``'s formulas is imported for it.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from flexjoint import ControllerSpec, PlantParams, paper_preset, simulate, simulate_batch
from flexjoint.cli import main
from flexjoint.controllers import CASCADE_PARAMS, FOU_TYPE1, GAIN_FIELDS, control, load_gains
from flexjoint.errors import ConfigError, ParameterError
from flexjoint.fuzzy_it2 import Footprint

# --------------------------------------------------------------------------------------------
# Plain-Python reference
# --------------------------------------------------------------------------------------------

NAMES = ["NB", "NS", "ZE", "PS", "PB"]
KP = [r.split() for r in ("NB NB NS NS ZE", "NB NS NS ZE PS", "NS NS ZE PS PS", "NS ZE PS PS PB", "ZE PS PS PB PB")]
KD = [r.split() for r in ("PB PB PS PS ZE", "PB PS PS ZE NS", "PS PS ZE NS NS", "PS ZE NS NS NB", "ZE NS NS NB NB")]
E_DOM, DE_DOM = (-math.pi, math.pi), (-5.0, 5.0)


def grades(x: float, lo: float, hi: float, beta: float, h: float) -> tuple[list[float], list[float]]:
    x = min(hi, max(lo, x))
    s = (hi - lo) / 4
    up = [max(0.0, 1.0 - abs(x - (lo + j * s)) / (s * (1.0 + beta))) for j in range(5)]
    low = [h * max(0.0, 1.0 - abs(x - (lo + j * s)) / (s * (1.0 - beta))) for j in range(5)]
    return low, up


def km(rules: list[tuple[float, float, float]]) -> tuple[float, float]:
    rules = sorted(rules)
    left, right = math.inf, -math.inf
    for k in range(len(rules) + 1):
        wl = [r[2] if m < k else r[1] for m, r in enumerate(rules)]
        wr = [r[1] if m < k else r[2] for m, r in enumerate(rules)]
        if sum(wl) > 0:
            left = min(left, sum(w * r[0] for w, r in zip(wl, rules, strict=True)) / sum(wl))
        if sum(wr) > 0:
            right = max(right, sum(w * r[0] for w, r in zip(wr, rules, strict=True)) / sum(wr))
    return left, right


def ref_it2(e: float, de: float, kpb: Sequence[float], kdb: Sequence[float], fou: dict) -> tuple[float, float]:
    le, ue = grades(e, *E_DOM, fou["blur"][0], fou["height"][0])
    ld, ud = grades(de, *DE_DOM, fou["blur"][1], fou["height"][1])
    out = []
    for table, (lo, up) in ((KP, kpb), (KD, kdb)):
        rules = [(lo + NAMES.index(table[i][j]) * (up - lo) / 4, le[i] * ld[j], ue[i] * ud[j])
                 for i in range(5) for j in range(5)]
        if fou["type_reduction"] == "km":
            y_l, y_r = km(rules)
            out.append((y_l + y_r) / 2)
        else:
            out.append(sum((f + g) * c for c, f, g in rules) / sum(f + g for _, f, g in rules))
    return out[0], out[1]


def ref_t1(e: float, de: float, kpb: Sequence[float], kdb: Sequence[float]) -> tuple[float, float]:
    return ref_it2(e, de, kpb, kdb, {"blur": (0.0, 0.0), "height": (1.0, 1.0), "type_reduction": "nt"})


def ref_episode(name: str, g: dict, p: dict, x0: Sequence[float], ref, d: np.ndarray | None,
                dt: float = 0.005, spc: int = 10, n_control: int = 200) -> tuple[float, np.ndarray, np.ndarray]:
    """``(cost, states, signals)`` of one episode of the cascade with IT2 (or type-1) regulators."""
    x = [float(v) for v in x0]
    states, signals, cost, j = [tuple(x)], [], 0.0, 0
    mgl = p["m"] * p["g"] * p["l"]
    for n in range(n_control):
        x1d, x1d_dot = ref(n * spc * dt)
        e1, e2 = x1d - x[0], x1d_dot - x[1]
        cost += abs(e1)
        dkp1 = dkd1 = dkp2 = dkd2 = 0.0
        for which, use in (("flr1", name in ("fuzzy-fuzzy", "fuzzy-pd")),):
            if use:
                b = g[which]
                dkp1, dkd1 = (ref_it2(e1, e2, b["kp"], b["kd"], b["fou"]) if "fou" in b
                              else ref_t1(e1, e2, b["kp"], b["kd"]))
        u1 = (g["kp1"] + dkp1) * e1 + (g["kd1"] + dkd1) * e2
        x3d = u1 * p["I_l"] / p["k"] + x[0] + mgl * math.cos(x[0]) / p["k"]
        e3, e4 = x3d - x[2], -x[3]
        if name in ("fuzzy-fuzzy", "pd-fuzzy"):
            b = g["flr2"]
            dkp2, dkd2 = (ref_it2(e3, e4, b["kp"], b["kd"], b["fou"]) if "fou" in b
                          else ref_t1(e3, e4, b["kp"], b["kd"]))
        u = (g["kp2"] + dkp2) * e3 + (g["kd2"] + dkd2) * e4 + u1 * p["I_l"] + mgl * math.cos(x[0])
        signals.append((x1d, x1d_dot, e1, x3d, u, dkp1, dkd1, dkp2, dkd2))
        for _ in range(spc):
            d1, d2 = (0.0, 0.0) if d is None else (float(d[j, 0]), float(d[j, 1]))
            f = [x[1], -(mgl / p["I_l"]) * math.cos(x[0]) - (p["k"] / p["I_l"]) * (x[0] - x[2]) + d1,
                 x[3], (p["k"] / p["I_m"]) * (x[0] - x[2]) - (p["mu"] / p["I_m"]) * x[3] + u / p["I_m"] + d2]
            x = [x[i] + dt * f[i] for i in range(4)]
            states.append(tuple(x))
            j += 1
    return cost, np.array(states), np.array(signals)


def ref_sine(t: float) -> tuple[float, float]:
    return math.sin(t), math.cos(t)


def ref_step(t: float) -> tuple[float, float]:
    return 1.0, 0.0


SIGNALS = ("x1d", "x1d_dot", "e1", "x3d", "u", "dkp1", "dkd1", "dkp2", "dkd2")
# Footprints that differ per regulator and per input; the second has β > 1/2 (no lower firing
# midway between peaks: the degenerate Karnik–Mendel case).
FOU1 = {"blur": (0.2, 0.35), "height": (0.8, 0.6)}
FOU2 = {"blur": (0.55, 0.1), "height": (0.9, 0.7)}


def it2_spec(name: str, tr: str, fou1: dict = FOU1, fou2: dict = FOU2) -> ControllerSpec:
    spec = paper_preset(name)
    return spec.with_footprint(Footprint(*fou1["blur"], *fou1["height"], tr), ("flr1",)).with_footprint(
        Footprint(*fou2["blur"], *fou2["height"], tr), ("flr2",))


def ref_gains(spec: ControllerSpec) -> dict:
    return {"kp1": spec.kp1, "kd1": spec.kd1, "kp2": spec.kp2, "kd2": spec.kd2,
            "flr1": spec.flr1.to_dict(), "flr2": spec.flr2.to_dict()}


def assert_close(a: np.ndarray, b: np.ndarray, tol: float = 1e-12) -> None:
    assert a.shape == b.shape
    for c in range(b.shape[1]):
        ok = ~np.isnan(b[:, c])
        scale = max(1.0, float(np.max(np.abs(b[ok, c]), initial=0.0)))
        assert float(np.max(np.abs(a[ok, c] - b[ok, c]), initial=0.0)) <= tol * scale, c


# --------------------------------------------------------------------------------------------
# Whole episodes
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("tr", ["km", "nt"])
@pytest.mark.parametrize("name", ["fuzzy-fuzzy", "fuzzy-pd", "pd-fuzzy"])
def test_it2_episode_equals_reference_loop(name, tr, perturbed_plant):
    spec = it2_spec(name, tr)
    x0 = (0.3, -0.4, 0.5, 0.7)
    traj = simulate(spec, reference="sine", disturbance="uniform", seed=11, plant=perturbed_plant, x0=x0)
    d = np.random.default_rng(11).uniform(-10, 10, size=(2000, 2))
    cost, states, sig = ref_episode(name, ref_gains(spec), perturbed_plant.to_dict(), x0, ref_sine, d)
    assert not traj.diverged
    assert abs(traj.cost - cost) <= 1e-12 * cost
    assert_close(traj.states, states)
    assert_close(np.column_stack([traj.signals[c] for c in SIGNALS]), sig)
    # the footprint matters: the type-1 episode differs
    t1 = simulate(paper_preset(name), reference="sine", disturbance="uniform", seed=11, plant=perturbed_plant, x0=x0)
    assert abs(t1.cost - traj.cost) > 1e-6


def test_it2_step_episode_and_oracle_sensitivity():
    spec = it2_spec("fuzzy-fuzzy", "km")
    traj = simulate(spec)
    cost, states, _ = ref_episode("fuzzy-fuzzy", ref_gains(spec), PlantParams().to_dict(), (0, 0, 0, 0), ref_step, None)
    assert abs(traj.cost - cost) <= 1e-12 * cost
    assert_close(traj.states, states)
    nudged = ref_gains(spec)
    nudged["flr1"]["fou"] = {**nudged["flr1"]["fou"], "height": [0.8 * (1 + 1e-8), 0.6]}
    _, states2, _ = ref_episode("fuzzy-fuzzy", nudged, PlantParams().to_dict(), (0, 0, 0, 0), ref_step, None)
    with pytest.raises(AssertionError):
        assert_close(traj.states, states2)


@pytest.mark.parametrize("tr", ["km", "nt"])
def test_type1_footprint_through_the_kernel_is_bitwise_type1(tr):
    t1 = paper_preset("fuzzy-fuzzy")
    it2 = t1.with_footprint(Footprint(0.0, 0.0, 1.0, 1.0, tr))
    assert it2.to_params().shape == (len(CASCADE_PARAMS),) and it2.label == f"fuzzy-fuzzy/it2-{tr}"
    a = simulate_batch(t1, disturbance="uniform", seeds=[3, 4], record=True, parallel=False)
    b = simulate_batch(it2, disturbance="uniform", seeds=[3, 4], record=True, parallel=False)
    assert np.array_equal(a.cost, b.cost) and np.array_equal(a.states, b.states)
    assert np.array_equal(a.signals, b.signals)


def test_mixed_batches_equal_separate_runs():
    t1, km, nt = paper_preset("fuzzy-fuzzy"), it2_spec("fuzzy-fuzzy", "km"), it2_spec("fuzzy-fuzzy", "nt")
    mixed = simulate_batch([t1, km, nt, t1], disturbance="uniform", seeds=[1, 2, 3, 4], parallel=False)
    assert mixed.gains.shape == (4, len(CASCADE_PARAMS))
    for b, spec in enumerate([t1, km, nt, t1]):
        alone = simulate_batch(spec, disturbance="uniform", seeds=b + 1, parallel=False)
        assert alone.cost[0] == mixed.cost[b]
    # a type-1 batch keeps the 14-column layout; named gains in both layouts
    assert simulate_batch([t1, t1], parallel=False).gains.shape == (2, len(GAIN_FIELDS))
    g = np.stack([km.to_params(), t1.to_params().tolist() + list(FOU_TYPE1.values())])
    by_name = simulate_batch("fuzzy-fuzzy", g, disturbance="uniform", seeds=[2, 1], parallel=False)
    assert by_name.cost.tolist() == [mixed.cost[1], mixed.cost[0]]
    back = by_name.episode(0).controller  # unpacked back to the IT2 spec (the fields fuzzy-fuzzy uses)
    assert back.flat() == {k: v for k, v in km.flat().items() if k not in ("kp", "kd")}
    with pytest.raises(ParameterError, match="14 or 24"):
        simulate_batch("fuzzy-fuzzy", np.zeros((1, 20)))


@settings(max_examples=40, deadline=None)
@given(x=st.lists(st.floats(-4, 4), min_size=4, max_size=4), r=st.floats(-3, 3),
       b=st.floats(0, 0.95), h=st.floats(0.05, 1), tr=st.sampled_from(["km", "nt"]))
def test_control_law_adjustments_stay_in_the_consequent_range(x, r, b, h, tr):
    spec = paper_preset("fuzzy-fuzzy").with_footprint(Footprint.of(b, h, tr))
    out = control(x, r, 0.0, spec)
    for dk, bounds in ((out.dkp1, spec.flr1.kp), (out.dkd1, spec.flr1.kd), (out.dkp2, spec.flr2.kp),
                       (out.dkd2, spec.flr2.kd)):
        assert min(bounds) - 1e-12 <= dk <= max(bounds) + 1e-12


def test_it2_approaches_type1_in_the_kernel():
    base = paper_preset("fuzzy-fuzzy")
    t1 = simulate(base, disturbance="uniform", seed=5).cost
    gaps = [abs(simulate(base.with_footprint(Footprint.of(eps, 1 - eps)), disturbance="uniform", seed=5).cost - t1)
            for eps in (1e-2, 1e-4, 1e-6)]
    assert gaps[0] > gaps[1] > gaps[2] and gaps[2] < 1e-3


# --------------------------------------------------------------------------------------------
# Specs, flat dicts and gains files
# --------------------------------------------------------------------------------------------


def test_flat_round_trip_and_labels():
    spec = it2_spec("fuzzy-pd", "nt")
    assert ControllerSpec.from_flat("fuzzy-pd", spec.flat()) == spec
    assert spec.label == "fuzzy-pd/it2-nt" and spec.flr_type == "it2-nt"
    assert set(spec.footprints()) == {"flr1"}  # flr2 is set but unused by fuzzy-pd
    mixed = paper_preset("fuzzy-fuzzy").with_footprint(Footprint(), ("flr2",))
    assert mixed.label == "fuzzy-fuzzy/flr1-t1,flr2-it2-km"
    shared = paper_preset("pd-fuzzy").with_flat(flr2_it2=2, flr2_blur=0.3, flr2_height=0.9)
    assert shared.flr2.fou == Footprint(0.3, 0.3, 0.9, 0.9, "nt")
    with pytest.raises(ConfigError, match="need flr1_it2"):
        ControllerSpec.from_flat("fuzzy-pd", {**paper_preset("fuzzy-pd").flat(), "flr1_blur_e": 0.2})
    with pytest.raises(ConfigError, match="needs flr1_height_e"):
        ControllerSpec.from_flat("fuzzy-pd", {**paper_preset("fuzzy-pd").flat(), "flr1_it2": 1, "flr1_blur": 0.2})
    with pytest.raises(ConfigError, match="must be 0"):
        ControllerSpec.from_flat("fuzzy-pd", {**paper_preset("fuzzy-pd").flat(), "flr1_it2": 3})
    with pytest.raises(ParameterError, match="blur"):
        paper_preset("fuzzy-pd").with_flat(flr1_it2=1, flr1_blur=1.0, flr1_height=0.5)


GAINS = """kp1 = 52.19
kd1 = 10.18
kp2 = 144.5
kd2 = 8.636
[fou]
blur = 0.2
height = [0.9, 0.7]
type_reduction = "nt"
[flr1]
kp = [15.27, -11.61]
kd = [0.1, -3.228]
[flr1.fou]
blur = 0.4
[flr2]
kp = [2.997, -16.94]
kd = [0.9537, -0.1]
"""


def test_gains_file_fou_tables(tmp_path):
    path = tmp_path / "g.toml"
    path.write_text(GAINS)
    spec = load_gains(path, "fuzzy-fuzzy")
    assert spec.flr1.fou == Footprint(0.4, 0.4, 0.9, 0.7, "nt")  # [flr1.fou] overrides blur only
    assert spec.flr2.fou == Footprint(0.2, 0.2, 0.9, 0.7, "nt")
    back = tmp_path / "back.toml"
    back.write_text(spec.to_toml())
    assert load_gains(back, "fuzzy-fuzzy") == spec
    only = GAINS.replace('[fou]\nblur = 0.2\nheight = [0.9, 0.7]\ntype_reduction = "nt"\n', "")
    path.write_text(only)
    spec = load_gains(path, "fuzzy-fuzzy")
    assert spec.flr1.fou == Footprint(0.4, 0.4, 0.75, 0.75, "km") and spec.flr2.fou is None


@pytest.mark.parametrize("edit, match", [
    (("blur = 0.2", "blurr = 0.2"), r"unknown key\(s\) 'blurr' in \[fou\]"),
    (("[flr1.fou]\nblur = 0.4", "[flr1.fou]\nwidth = 0.4"), r"unknown key\(s\) 'width' in \[flr1.fou\]"),
    (("blur = 0.2", "blur = 1.2"), r"\[fou\] in gains file .* blur"),
    (("height = [0.9, 0.7]", "height = [0.9, 0.0]"), r"height .* must be in \(0, 1\]"),
    (('type_reduction = "nt"', 'type_reduction = "ekm"'), r"type_reduction must be one of"),
    (("height = [0.9, 0.7]", "height = [0.9, 0.7, 0.5]"), r"one number or a pair"),
    (("[fou]\nblur = 0.2", "fou = 3\n[x]\nblur = 0.2"), r"unknown key|must be a table"),
])
def test_gains_file_fou_errors(tmp_path, edit, match):
    path = tmp_path / "g.toml"
    path.write_text(GAINS.replace(*edit))
    with pytest.raises(ConfigError, match=match):
        load_gains(path, "fuzzy-fuzzy")


# --------------------------------------------------------------------------------------------
# Command line
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("argv, option", [
    (["--flr-type", "it2", "--fou-blur", "1.0"], "--fou-blur"),
    (["--flr-type", "it2", "--fou-blur", "-0.1"], "--fou-blur"),
    (["--flr-type", "it2", "--fou-height", "0"], "--fou-height"),
    (["--flr-type", "it2", "--fou-height", "1.5"], "--fou-height"),
    (["--flr-type", "it2", "--type-reduction", "ekm"], "--type-reduction"),
    (["--fou-blur", "0.3"], "--fou-blur"),
    (["--flr-type", "t1", "--type-reduction", "km"], "--type-reduction"),
    (["--flr-type", "it2", "--controller", "pd-pd"], "--flr-type"),
    (["--flr-type", "it2", "--type-reduction", "km,nt"], "--type-reduction"),
])
@pytest.mark.parametrize("command", ["simulate", "tune", "benchmark"])
def test_cli_footprint_options_are_checked(command, argv, option, capsys, tmp_path):
    if command == "benchmark" and ("--controller" in argv or "km,nt" in argv):
        return  # benchmark has no --controller and takes km,nt
    if command == "tune" and "km,nt" in argv:
        argv = argv[:-1] + ["ekm,nt"]
    extra = {"simulate": [], "tune": ["--study", str(tmp_path / "s.sqlite")] + (
        [] if "--controller" in argv else ["--controller", "fuzzy-fuzzy"]),
        "benchmark": ["--output", str(tmp_path / "b")]}[command]
    assert main([command, *argv, *extra]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and option in err and "Traceback" not in err
    assert not (tmp_path / "s.sqlite").exists() and not (tmp_path / "b").exists()


def test_cli_simulate_it2_records_the_footprint(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["simulate", "--flr-type", "it2", "--fou-blur", "0.3", "--type-reduction", "nt",
                 "--output", str(out), "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    assert res["flr_type"] == "it2-nt"
    assert res["footprint"]["flr1"] == {"blur": [0.3, 0.3], "height": [0.75, 0.75], "type_reduction": "nt"}
    run = json.loads((out / "run.json").read_text())
    assert run["gains"]["flr2"]["fou"]["type_reduction"] == "nt"
    assert (out / "footprint_flr1.png").stat().st_size > 0 and (out / "footprint_flr2.svg").exists()
    spec = paper_preset("fuzzy-fuzzy").with_footprint(Footprint.of(0.3, 0.75, "nt"))
    assert res["cost"] == simulate(spec).cost
    # the written gains file is read back as the same IT2 controller
    assert main(["simulate", "--gains", str(out / "gains.toml"), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["cost"] == res["cost"]
    # --flr-type t1 drops the file's footprint
    assert main(["simulate", "--gains", str(out / "gains.toml"), "--flr-type", "t1", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["cost"] == simulate(paper_preset("fuzzy-fuzzy")).cost


# --------------------------------------------------------------------------------------------
# Tuning spaces and stability
# --------------------------------------------------------------------------------------------


def test_it2_space(tmp_path):
    from flexjoint.tuning import flr_space
    from flexjoint.tuning.space import SearchSpace, space_from_toml, with_footprint

    base = flr_space("fuzzy-fuzzy", paper_preset("pd-pd"))
    s = with_footprint(base, "nt")
    assert s.is_it2 and s.dim == 12 and s.fixed["flr1_it2"] == 2.0 and s.bounds["flr2_height"] == (0.4, 1.0)
    p = {n: lo for n, (lo, _) in s.bounds.items()}
    row = s.gains_array([p])[0]
    assert row.shape == (len(CASCADE_PARAMS),) and s.columns("flr1_blur") == (15, 16)
    assert s.spec(p).flr1.fou == Footprint(0.0, 0.0, 0.4, 0.4, "nt")
    assert np.array_equal(s.spec(p).to_params(), row)
    assert SearchSpace.from_dict(json.loads(s.to_json())) == s
    fixed = with_footprint(base, "km", blur=0.25)
    assert "flr1_blur" in fixed.fixed and "flr1_blur" not in fixed.bounds
    f = tmp_path / "space.toml"
    f.write_text("[bounds]\nflr1_blur = [0.1, 0.2]\n[fixed]\nflr2_height_e = 0.5\nflr2_height_de = 0.6\n")
    s2 = space_from_toml(f, s)
    assert s2.bounds["flr1_blur"] == (0.1, 0.2) and "flr2_height" not in s2.bounds
    assert s2.spec({n: lo for n, (lo, _) in s2.bounds.items()}).flr2.fou.height_de == 0.6
    with pytest.raises(ConfigError, match="not tuned"):
        SearchSpace("fuzzy-fuzzy", {**base.bounds, "flr1_it2": (0, 2), "flr1_blur": (0, 0.5),
                                    "flr1_height": (0.5, 1)}, base.fixed)
    with pytest.raises(ParameterError, match="upper bound of flr1_blur"):
        with_footprint(base, bounds={"flr1_blur": (0.0, 1.0)})
    with pytest.raises(ConfigError, match="fuzzy controller"):
        with_footprint(SearchSpace("pd-pd", {"kp1": (0, 1)}, {"kd1": 1, "kp2": 1, "kd2": 1}))


def test_it2_stability_check_and_safe_tuner_columns():
    from flexjoint.analysis import spectral_radius_batch
    from flexjoint.tuning import flr_space, make_tuner
    from flexjoint.tuning.space import with_footprint

    t1 = paper_preset("fuzzy-fuzzy")
    limit = t1.with_footprint(Footprint(0.0, 0.0, 1.0, 1.0))
    r1 = spectral_radius_batch("fuzzy-fuzzy", t1.to_array())
    assert spectral_radius_batch("fuzzy-fuzzy", limit.to_params()) == pytest.approx(r1, rel=1e-12)
    # asymmetric domains: Δk(0, 0) of the IT2 regulator differs from type-1's, and the check sees it
    dom = {"e_domain": (-2.0, 3.0), "de_domain": (-5.0, 4.0)}
    it2 = t1.with_footprint(Footprint.of(0.4, 0.5))
    a = spectral_radius_batch("fuzzy-fuzzy", it2.to_params(), **dom)
    b = spectral_radius_batch("fuzzy-fuzzy", it2.to_array(), **dom)
    assert abs(a[0] - b[0]) > 1e-6
    space = with_footprint(flr_space("fuzzy-fuzzy", paper_preset("pd-pd")), "km")
    tuner = make_tuner("safe-bo", space, 0, 20)
    x = np.array([[(lo + hi) / 2 for lo, hi in space.bounds.values()]])
    expected = spectral_radius_batch("fuzzy-fuzzy", space.gains_array([space.from_vector(x[0])]),
                                     method=("euler", "zoh")) < 1
    assert tuner.certify(x).tolist() == expected.tolist()


def test_tune_cli_it2_default_tuner_and_resume(tmp_path, capsys):
    argv = ["tune", "--controller", "pd-fuzzy", "--flr-type", "it2", "--type-reduction", "nt", "--fou-blur", "0.3",
            "--fix-gains", "paper", "--study", str(tmp_path / "s.sqlite"), "--budget", "6", "--no-progress", "--json",
            "--gains-out", str(tmp_path / "g.toml")]
    assert main(argv) == 0
    first = json.loads(capsys.readouterr().out)
    fou = first["gains"]["flr2"]["fou"]
    assert fou["type_reduction"] == "nt" and fou["blur"] == [0.3, 0.3] and 0.4 <= fou["height"][0] <= 1.0
    assert first["best_params"]["flr2_it2"] == 2.0 and first["episodes"] == 6
    spec = load_gains(tmp_path / "g.toml", "pd-fuzzy")
    assert spec.label == "pd-fuzzy/it2-nt"
    assert main(argv) == 0  # resumed: nothing new runs, the same recommendation
    again = json.loads(capsys.readouterr().out)
    assert again["best_params"] == first["best_params"] and again["episodes"] == 6
    # the study stores the space: the type-1 command on the same file is refused, not mixed
    assert main(["tune", "--controller", "pd-fuzzy", "--fix-gains", "paper", "--study", str(tmp_path / "s.sqlite"),
                 "--budget", "6", "--no-progress"]) == 2
    assert "space" in capsys.readouterr().err


def test_paper_protocol_with_it2_regulators():
    from flexjoint.tuning import tune_paper_protocol

    res = tune_paper_protocol("random", seed=3, budget=4, parallel=False, type_reduction="km")
    ff = res.specs["fuzzy-fuzzy"]
    assert ff.label == "fuzzy-fuzzy/it2-km" and res.specs["pd-pd"].label == "pd-pd"
    assert res.specs["pd-fuzzy"].label == "pd-fuzzy/it2-km"
    stage1 = res.specs["pd-pd"]
    assert (ff.kp1, ff.kd1, ff.kp2, ff.kd2) == (stage1.kp1, stage1.kd1, stage1.kp2, stage1.kd2)


def test_benchmark_it2_rows():
    from flexjoint.benchmark import BenchmarkOptions, it2_entries
    from flexjoint.benchmark.runner import _select_entries

    rows = it2_entries(("km", "nt"), height=0.8)
    assert [e.name for e in rows][:3] == ["fuzzy-fuzzy/it2-km", "fuzzy-pd/it2-km", "pd-fuzzy/it2-km"]
    assert all(e.published().label == e.name for e in rows)
    assert rows[0].published().flr1.fou == Footprint(0.25, 0.25, 0.8, 0.8, "km")
    space = rows[5].tuning.space({"pd-pd": paper_preset("pd-pd")})
    assert space.fixed["flr2_it2"] == 2.0 and space.fixed["flr2_height"] == 0.8 and "flr2_blur" in space.bounds
    names = [e.name for e in _select_entries(BenchmarkOptions(it2={"type_reduction": ("nt",)}))[0]]
    assert "pd-fuzzy/it2-nt" in names and "fuzzy-fuzzy/it2-km" not in names
    assert not any("it2" in n for n in (e.name for e in _select_entries(BenchmarkOptions())[0]))


def test_analysis_of_an_it2_controller():
    from flexjoint.analysis import linearize, spectral_radius_batch
    from flexjoint.analysis.linear import zero_error_adjustments

    dom = {"e_domain": (-2.0, 3.0), "de_domain": (-5.0, 4.0)}
    it2 = paper_preset("fuzzy-fuzzy").with_footprint(Footprint.of(0.4, 0.5, "nt"))
    lin = linearize(it2, **dom)
    assert lin.adjustments != zero_error_adjustments(paper_preset("fuzzy-fuzzy"), **dom)
    assert max(lin.fd_error.values()) < 1e-4  # the exact Jacobian agrees with the compiled IT2 law
    rho = spectral_radius_batch("fuzzy-fuzzy", it2.to_params(), method="euler", **dom)[0]
    from flexjoint.analysis.linear import discretize

    assert discretize(lin, "euler").spectral_radius == pytest.approx(rho, rel=1e-9)
