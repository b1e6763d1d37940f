"""The paper's printed numbers and the checks behind ``results.json["paper_comparison"]``.

Every ``reproduced`` value of a ``reproduce --quick`` run is recomputed here by an
independent route: the plain-Python episode loop of ``tests/test_kernel.py`` (not the
compiled kernel), ``scipy.signal.ss2tf`` on hand-built state-space matrices (not the SymPy
derivation), hand-written Jacobians, and plain loops over the recorded studies.
"""

from __future__ import annotations

import itertools
import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from flexjoint import PlantParams, paper_preset
from flexjoint.errors import ConfigError
from flexjoint.paper import (
    CASCADES,
    TF_SLIPS,
    PaperReported,
    Printed,
    episodes_to_within,
    jacobian_check,
    match_order,
    paper_reported,
    transfer_function_check,
    x3_reversals,
)
from test_kernel import gains_dict, numpy_uniform, reference_episode

P = PlantParams()
PLANT = P.to_dict()
KP1, KD1, KP2, KD2 = 52.19, 10.18, 144.5, 8.636  # typed from the paper


def step_ref(t: float) -> tuple[float, float]:
    return (1.0 if t < 10.0 else 0.0), 0.0


def sine_ref(t: float) -> tuple[float, float]:
    return math.sin(t), math.cos(t)


def oracle(name: str, reference: Any = step_ref, d: np.ndarray | None = None) -> Any:
    return reference_episode(name, gains_dict(paper_preset(name)), PLANT, (0.0, 0.0, 0.0, 0.0), reference, d)


# ------------------------------------------------------------------ the data file


def test_printed_values_are_the_papers() -> None:
    """The package data holds the printed numbers (typed again here from the paper)."""
    rep = paper_reported()
    assert {n: rep.costs[n].text for n in CASCADES} == {
        "fuzzy-fuzzy": "7.50", "pd-pd": "8.54", "fuzzy-pd": "7.25", "pd-fuzzy": "8.71"}
    assert rep.cost_sign == -1 and set(rep.retuned) == {"fuzzy-pd", "pd-fuzzy"}
    assert [x.text for x in rep.tf_num] == ["531.2942", "12760.455"]
    assert [x.text for x in rep.tf_den] == ["0.3", "18.636", "274.5", "1624.5846", "12676.455"]
    assert [(a.value, b.value) for a, b in rep.tf_poles] == [
        (-43.3921, 0.0), (-16.1253, 0.0), (-1.3013, 7.6613), (-1.3013, -7.6613)]
    assert [[x.value for x in r] for r in rep.jacobian] == [
        [0, 1, 0, 0], [-52.19, -10, 100, 0], [0, 0, 0, 1], [0, 0, -815, -29.12]]
    assert [[x.value for x in r] for r in rep.jacobian_worst] == [
        [0, 1, 0, 0], [-40.58, -6.772, 100, 0], [0, 0, 0, 1], [0, 0, -758.53, -28.79]]
    assert {(a.value, abs(b.value)) for a, b in rep.jacobian_eigs} == {(-5.0, 5.2144), (-14.56, 24.5562)}
    assert {(a.value, abs(b.value)) for a, b in rep.jacobian_worst_eigs} == {(-3.386, 5.3958), (-14.395, 23.4801)}
    assert rep.overshoot_pct["fuzzy-fuzzy"].value == 3.68 and rep.overshoot_pct["pd-pd"].value == 0
    assert rep.equilibrium_error["pd-pd"].value == 3.9e-5
    assert rep.equilibrium_error["fuzzy-fuzzy"].value == -7.15e-7
    assert (rep.single_pd_gains[0].value, rep.single_pd_gains[1].value) == (117.0, 29.99)
    assert rep.episodes_per_stage.value == 150
    assert len(rep.future_work) == 3


def test_data_file_ships_with_the_package() -> None:
    from importlib import resources

    assert resources.files("flexjoint").joinpath("data/paper_reported.toml").is_file()
    text = (Path(__file__).resolve().parents[1] / "pyproject.toml").read_text(encoding="utf-8")
    assert '"data/*.toml"' in text


@pytest.mark.parametrize(("text", "half"), [("1624.5846", 5e-5), ("7.50", 5e-3), ("3.9e-5", 5e-7),
                                            ("-7.15e-7", 5e-10), ("100", 0.0), ("0", 0.0), ("-10", 0.0)])
def test_printed_precision(text: str, half: float) -> None:
    p = Printed(text)
    assert p.half_unit == pytest.approx(half, rel=1e-12, abs=0)
    assert p.reproduced_by(p.value + 0.99 * half)
    assert not p.reproduced_by(p.value + 1.01 * half + 1e-9 * max(1.0, abs(p.value)))


def test_bad_data_is_a_config_error() -> None:
    from importlib import resources

    import tomllib

    data = tomllib.loads(resources.files("flexjoint").joinpath("data/paper_reported.toml").read_text("utf-8"))
    with pytest.raises(ConfigError, match="unknown key"):
        PaperReported.from_mapping({**data, "extra": {}})
    with pytest.raises(ConfigError, match="unknown key"):
        PaperReported.from_mapping({**data, "costs": {**data["costs"], "pd_pd": "1"}})
    with pytest.raises(ConfigError, match="missing"):
        PaperReported.from_mapping({k: v for k, v in data.items() if k != "sine"})
    with pytest.raises(ConfigError, match="not a number"):
        Printed("seven")
    with pytest.raises(ConfigError, match="strings of digits"):
        PaperReported.from_mapping({**data, "costs": {**data["costs"], "pd-pd": 8.54}})


# ------------------------------------------------------------------ independent references


def hand_closed_loop(kp1: float, kd1: float, kp2: float, kd2: float) -> tuple[np.ndarray, np.ndarray]:
    """Linear nominal cascade (g = 0) as x' = A x + b r + b_v r', written out by hand."""
    il, im, k, mu = P.I_l, P.I_m, P.k, P.mu
    # u = kp2 (x3d - x3) - kd2 x4 + uPD1 I_l, x3d = uPD1 I_l/k + x1, uPD1 = kp1 (r - x1) + kd1 (r' - x2)
    # du/dx1 = kp2 (1 - kp1 I_l/k) - kp1 I_l, du/dx2 = -(kp2 kd1 I_l/k + kd1 I_l), du/dx3 = -kp2, du/dx4 = -kd2
    ku = np.array([kp2 * (1 - kp1 * il / k) - kp1 * il, -(kp2 * kd1 * il / k + kd1 * il), -kp2, -kd2])
    kr = kp2 * kp1 * il / k + kp1 * il
    kv = kp2 * kd1 * il / k + kd1 * il
    a = np.array([[0, 1, 0, 0], [-k / il, 0, k / il, 0], [0, 0, 0, 1], [k / im, 0, -k / im, -mu / im]], float)
    b = np.array([0, 0, 0, 1 / im])
    a_cl = a + np.outer(b, ku)
    return a_cl, np.column_stack([b * kr, b * kv])


def hand_tf() -> tuple[np.ndarray, np.ndarray]:
    """X1/X1d with r' = s r (scipy.signal.ss2tf of the hand-built loop), leading coefficient I_l I_m."""
    from scipy.signal import ss2tf

    a_cl, bb = hand_closed_loop(KP1, KD1, KP2, KD2)
    c = np.array([[1.0, 0, 0, 0]])
    num_r, den = ss2tf(a_cl, bb, c, np.zeros((1, 2)), input=0)
    num_v, _ = ss2tf(a_cl, bb, c, np.zeros((1, 2)), input=1)
    num = np.ravel(num_r) + np.append(np.ravel(num_v)[1:], 0.0)  # + s · (num_v), degrees aligned
    scale = P.I_l * P.I_m / den[0]
    num = num * scale
    while abs(num[0]) < 1e-9 * np.max(np.abs(num)):  # leading coefficients that are zero but for rounding
        num = num[1:]
    return num, den * scale


def hand_jacobian(kp1: float, kd1: float, kp2: float, kd2: float) -> np.ndarray:
    return np.array([[0, 1, 0, 0], [-kp1, -kd1, P.k / P.I_l, 0], [0, 0, 0, 1],
                     [0, 0, -(P.k + kp2) / P.I_m, -(P.mu + kd2) / P.I_m]], float)


def worst_gains() -> tuple[float, float, float, float]:
    return KP1 - 11.61, KD1 - 3.228, KP2 - 16.94, KD2 - 0.1  # min(l, u) of each published bound pair


def settling(t: np.ndarray, x1: np.ndarray, band: float = 0.02) -> float:
    out = np.nonzero(np.abs(x1 - 1.0) > band)[0]
    return float(t[out[-1] + 1]) if out.size else 0.0


def pairs_close(got: list[list[float]], want: list[complex], tol: float) -> None:
    assert len(got) == len(want)
    for (re, im), z in zip(got, want, strict=True):
        assert abs(complex(re, im) - z) <= tol * max(1.0, abs(z)), (re, im, z)


# ------------------------------------------------------------------ the checks themselves


def test_transfer_function_check_against_a_state_space_derivation() -> None:
    num, den = hand_tf()
    tfc = transfer_function_check()
    np.testing.assert_allclose(tfc.num, num, rtol=1e-9)
    np.testing.assert_allclose(tfc.den, den, rtol=1e-9)
    assert tfc.scale == P.I_l * P.I_m
    # derived vs printed: s^1 of the numerator and s^3, s^1, s^0 of the denominator differ
    assert tfc.differing == ("num s^1", "den s^3", "den s^1", "den s^0")
    # the two slips that reproduce printed digits, checked by hand
    assert round(P.I_l * KP1 * KD1, 4) == 531.2942
    assert round(P.I_l * KD2 + P.k * P.mu, 3) == 18.636
    assert tfc.explained == {"num s^1": ("numerator factored wrongly",),
                             "den s^3": ("friction times stiffness in the s³ term",),
                             "den s^1": (), "den s^0": ()}
    assert len(tfc.slips) == len(TF_SLIPS)
    for s in tfc.slips:
        assert s.reproduces_printed == (s.name in ("numerator factored wrongly",
                                                   "friction times stiffness in the s³ term")), s.name
    assert tfc.printed_poles_are_roots
    assert tfc.dc_gain == pytest.approx(1.0, abs=1e-12)
    assert tfc.printed_dc_gain == 12760.455 / 12676.455


def test_jacobian_check_finds_the_rounded_gain() -> None:
    for worst, gains in ((False, (KP1, KD1, KP2, KD2)), (True, worst_gains())):
        jc = jacobian_check(worst)
        np.testing.assert_allclose(jc.matrix, hand_jacobian(*gains), rtol=1e-12)
        assert [(i, j) for i, j, _, _ in jc.differing_entries] == [(1, 1)]
        assert jc.kd1_from_entry == pytest.approx(10.0, abs=1e-9)
        assert jc.kd1_from_eigs == pytest.approx(10.0, abs=1e-9)
        rounded = list(gains)
        rounded[1] = gains[1] - KD1 + 10.0
        want = np.linalg.eigvals(hand_jacobian(*rounded))
        pairs_close([[z.real, z.imag] for z in match_order(jc.eigs_with_inferred, list(want))], list(want), 1e-9)
        assert jc.printed_eigs_are_of_printed_matrix
    # without FLRs kd1 = 10 reproduces every printed digit; the FLR case was computed from rounded entries
    assert jacobian_check(False).inferred_reproduces_eigs
    assert not jacobian_check(True).inferred_reproduces_eigs


def test_episodes_to_within_and_reversals_by_hand() -> None:
    assert episodes_to_within([10.0, 5.0, 4.4, 4.1, 4.0], 0.10) == 3
    assert episodes_to_within([4.0], 0.1) == 1
    assert episodes_to_within([], 0.1) is None
    t = np.linspace(0, 1, 11)
    x = np.array([0, 1, 2, 1, 0, 1, 1, 2, 3, 2, 2], float)
    # increments +,+,-,-,+,0,+,+,-,0 -> signs without zeros + + - - + + + - : 3 reversals
    assert x3_reversals(t, x, 2.0) == 3
    assert x3_reversals(t, x, 0.35) == 1


def test_match_order_pairs_nearest() -> None:
    assert match_order([3 + 0j, 1 - 1j, 1 + 1j], [1 + 1j, 1 - 1j, 3]) == [1 + 1j, 1 - 1j, 3]


# ------------------------------------------------------------------ results.json, recomputed


def _recompute(key: str, res: dict[str, Any]) -> Any:
    """The reproduced value of row ``key``, recomputed without flexjoint's formulas."""
    seeds = res["options"]["eval_seeds"]
    if key.startswith("cost_uniform_"):
        name = key.removeprefix("cost_uniform_")
        return float(np.mean([oracle(name, d=numpy_uniform(s, 2000)).cost for s in seeds]))
    if key.startswith("cost_") and key != "cost_ratio":
        return oracle(key.removeprefix("cost_")).cost
    if key == "cost_ratio":
        return oracle("fuzzy-fuzzy").cost / oracle("pd-pd").cost
    if key.startswith("overshoot_"):
        r = oracle(key.removeprefix("overshoot_"))
        return 100.0 * max(0.0, float(np.max(r.states[:, 0])) - 1.0)
    if key == "faster_settling":
        tf_, tp = (settling(np.arange(2001) * 0.005, oracle(n).states[:, 0]) for n in ("fuzzy-fuzzy", "pd-pd"))
        return f"{'fuzzyPD' if tf_ < tp else 'PD'} ({tf_:.4g} s vs {tp:.4g} s)"
    if key.startswith("equilibrium_error_"):
        return float(oracle(key.removeprefix("equilibrium_error_")).signals[-1, 2])
    if key == "x3_smoothness":
        t = np.arange(2001) * 0.005
        rf, rp = oracle("fuzzy-fuzzy"), oracle("pd-pd")
        until = max(min(settling(t, rf.states[:, 0]), settling(t, rp.states[:, 0])), 0.5)
        tv = [float(np.sum(np.abs(np.diff(r.states[t < until, 3])))) for r in (rf, rp)]
        rev = []
        for r in (rf, rp):
            x3 = r.states[t < until, 2]
            signs = [np.sign(b - a) for a, b in itertools.pairwise(x3) if b != a]
            rev.append(sum(1 for a, b in itertools.pairwise(signs) if a != b))
        return (f"{'fuzzyPD' if tv[0] < tv[1] else 'PD'}: motor-velocity total variation {tv[0]:.4g} vs "
                f"{tv[1]:.4g} rad/s; x3 reverses {rev[0]} vs {rev[1]} times")
    if key == "gain_adjustments":
        sig = oracle("fuzzy-fuzzy").signals
        c1, c2 = np.corrcoef(sig[:, 5], sig[:, 6])[0, 1], np.corrcoef(sig[:, 7], sig[:, 8])[0, 1]
        return f"correlation {c1:.4f} (FLR1), {c2:.4f} (FLR2)"
    if key == "sine":
        jf, jp = oracle("fuzzy-fuzzy", sine_ref).cost, oracle("pd-pd", sine_ref).cost
        return f"{'fuzzyPD' if jf < jp else 'PD'}: J = {jf:.4f} vs {jp:.4f} rad"
    if key == "single_pd":
        r = oracle("single-pd")
        return r.diverged, (len(r.states) - 1) * 0.005
    if key in ("tf_num", "tf_den"):
        num, den = hand_tf()
        return (num if key == "tf_num" else den).tolist()
    if key == "tf_poles":
        return list(np.roots(hand_tf()[1]))
    if key == "tf_dc_gain":
        num, den = hand_tf()
        return num[-1] / den[-1]
    if key in ("jacobian", "jacobian_worst"):
        return hand_jacobian(*(worst_gains() if key == "jacobian_worst" else (KP1, KD1, KP2, KD2))).tolist()
    if key in ("jacobian_eigs", "jacobian_worst_eigs"):
        m = hand_jacobian(*(worst_gains() if key == "jacobian_worst_eigs" else (KP1, KD1, KP2, KD2)))
        return list(np.linalg.eigvals(m))
    stages = res["studies"]["paper"]["stages"]
    if key == "episodes_per_stage":
        return float(len(stages["stage1"]["best_so_far"]))
    if key == "convergence":
        out = []
        for s in ("stage1", "stage2"):
            b = stages[s]["best_so_far"]
            out.append(next(i + 1 for i, v in enumerate(b) if v is not None and v <= b[-1] * 1.1))
        return out
    if key == "better_ablation":
        from flexjoint import ControllerSpec

        tv = res["tuned_values"]["paper_protocol"]
        j = {n: reference_episode(n, gains_dict(ControllerSpec.from_mapping(n, tv[n])), PLANT, (0, 0, 0, 0),
                                  step_ref, None).cost for n in ("fuzzy-pd", "fuzzy-fuzzy")}
        better = "fuzzy+PD" if j["fuzzy-pd"] < j["fuzzy-fuzzy"] else "fuzzy+fuzzy"
        return f"{better} better: J = {j['fuzzy-pd']:.4g} vs {j['fuzzy-fuzzy']:.4g} rad"
    raise AssertionError(f"no independent recomputation for row {key!r}")


def _same(key: str, got: Any, want: Any) -> None:
    if key == "single_pd":
        diverged, at = want
        assert diverged and got.startswith(f"Euler: diverges at t = {at:.3g} s"), got
    elif key in ("tf_poles", "jacobian_eigs", "jacobian_worst_eigs"):
        pairs_close(got, match_order(want, [complex(a, b) for a, b in got]), 1e-7)
    elif isinstance(want, str):
        assert got == want, (key, got, want)
    elif isinstance(want, list) and want and isinstance(want[0], list):
        np.testing.assert_allclose(np.array(got), np.array(want), rtol=1e-12, atol=1e-12)
    elif isinstance(want, list) and all(isinstance(v, int) for v in want):
        assert got == want, key
    elif isinstance(want, list):
        np.testing.assert_allclose(got, want, rtol=1e-8)
    elif key.startswith("equilibrium_error_"):
        assert abs(got - want) <= 1e-12, (key, got, want)
    else:
        assert got == pytest.approx(want, rel=1e-9, abs=1e-12), (key, got, want)


def test_every_reproduced_value_recomputed(quick_run: Path) -> None:
    res = json.loads((quick_run / "results.json").read_text())
    rows, trace = res["paper_comparison"], res["paper_comparison_trace"]
    assert len(rows) >= 14 and len(rows) == len(trace)
    assert all(set(r) == {"quantity", "paper", "reproduced", "difference", "explanation"} for r in rows)
    assert all(r["explanation"] for r in rows)
    keys = [t["key"] for t in trace]
    assert len(set(keys)) == len(keys)
    assert all(t["computed_by"] for t in trace)
    assert [t["quantity"] for t in trace] == [r["quantity"] for r in rows]
    # one row per printed quantity of the data file (the four costs twice: without and with disturbance)
    assert {f"cost_{n}" for n in CASCADES} | {f"cost_uniform_{n}" for n in CASCADES} <= set(keys)
    assert {"tf_num", "tf_den", "tf_poles", "jacobian", "jacobian_eigs", "jacobian_worst", "jacobian_worst_eigs",
            "single_pd", "sine", "overshoot_fuzzy-fuzzy", "overshoot_pd-pd", "equilibrium_error_pd-pd",
            "equilibrium_error_fuzzy-fuzzy", "episodes_per_stage", "convergence", "better_ablation"} <= set(keys)
    for key, row in zip(keys, rows, strict=True):
        _same(key, row["reproduced"], _recompute(key, res))
        d = row["difference"]
        if isinstance(row["paper"], (int, float)) and isinstance(row["reproduced"], (int, float)):
            assert d["absolute"] == pytest.approx(row["reproduced"] - row["paper"], abs=1e-12)
            if row["paper"] != 0:
                assert d["relative"] == pytest.approx(d["absolute"] / abs(row["paper"]), rel=1e-12)
    # the report shows the same table
    report = (quick_run / "report.md").read_text()
    assert "## 9. The paper's numbers, side by side" in report
    assert report.count("\n| cost J of ") >= 8


def test_conventions_and_integrator_sections(quick_run: Path) -> None:
    res = json.loads((quick_run / "results.json").read_text())
    conv = res["conventions"]
    groups = {v["group"] for v in conv["variants"]}
    assert groups == {"defaults", "control period", "Euler step", "cost samples", "cost sampled", "disturbance",
                      "integrator"}
    assert conv["variants"][0]["key"] == "default" and len(conv["closest"]) == 3
    # the defaults row is flexjoint's plain cost; the 201-sample row adds |x1d(10) - x1(10)| by hand
    r = oracle("pd-pd")
    by_key = {v["key"]: v for v in conv["variants"]}
    assert by_key["default"]["costs"]["pd-pd"] == pytest.approx(r.cost, rel=1e-12)
    assert by_key["samples=201"]["costs"]["pd-pd"] == pytest.approx(r.cost + abs(0.0 - r.states[-1, 0]), rel=1e-12)
    assert by_key["sampled=after"]["costs"]["pd-pd"] == pytest.approx(
        sum(abs(1.0 - r.states[10 * (n + 1), 0]) for n in range(200)), rel=1e-12)
    tc = reference_episode("pd-pd", gains_dict(paper_preset("pd-pd")), PLANT, (0, 0, 0, 0), step_ref, None,
                           steps_per_control=6, n_control=333)
    assert by_key["Tc=0.03"]["costs"]["pd-pd"] == pytest.approx(tc.cost, rel=1e-12)
    assert not conv["any_reproduces"]
    report = (quick_run / "report.md").read_text()
    assert "No single change of convention reproduces the printed costs" in report
    it = res["integrators"]
    euler = next(x for x in it["free_oscillation"] if x["integrator"] == "euler")
    omega2 = P.k * (1 / P.I_l + 1 / P.I_m)
    assert euler["step_factor"] == pytest.approx(math.sqrt(1 + omega2 * 0.005**2), rel=1e-12)
    assert euler["measured_rate"] == pytest.approx(euler["predicted_rate"], rel=1e-6)
    rk4 = next(x for x in it["free_oscillation"] if x["integrator"] == "rk4")
    y = math.sqrt(omega2) * 0.005
    assert rk4["step_factor"] == pytest.approx(math.sqrt(1 - y**6 / 72 + y**8 / 576), rel=1e-12)
    exact = next(x for x in it["free_oscillation"] if x["integrator"] == "exact")
    assert abs(exact["measured_rate"]) < 1e-6
    assert it["closed_loop_costs"]["pd-pd"]["euler"] == pytest.approx(oracle("pd-pd").cost, rel=1e-12)
    assert it["closed_loop_costs"]["single-pd"]["exact"] is None  # diverges (strict JSON)
    assert "## 11. The integrator artefact" in report and "## 10. Sensitivity" in report


def test_free_oscillation_rates_follow_the_eigenvalues() -> None:
    from flexjoint.artefact import free_oscillation

    for dt in (0.005, 0.0025):
        e = free_oscillation("euler", dt=dt, duration=2.0)
        omega = math.sqrt(P.k * (1 / P.I_l + 1 / P.I_m))
        assert e.predicted_rate == pytest.approx(math.log(math.hypot(1, omega * dt)) / dt, rel=1e-12)
        assert e.period_rate == pytest.approx(e.predicted_rate, rel=1e-9)
        # the undamped Euler map scales the (q, q'/ω) amplitude by exactly |1 + jω dt| per step
        np.testing.assert_allclose(e.amplitude[1:] / e.amplitude[:-1], math.hypot(1, omega * dt), rtol=1e-9)
    damped = free_oscillation("exact", mu=0.1, duration=5.0)
    lam = max(damped.eigs, key=lambda z: z.imag)
    assert damped.measured_rate == pytest.approx(lam.real, rel=1e-3)
