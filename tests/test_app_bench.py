"""The bench behind ``flexjoint app``, without a browser or Dash.

Checked against independent computations: the costs against ``flexjoint simulate --json``
(the CLI's own path from a gains file), the stability verdict against finite differences of
the simulator's one-control-period map, the form's scenario against the scenarios built by
hand, the Tune button's command line against ``flexjoint tune``'s own parser, and its study
against the same study run in-process.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import threading
import types
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import flexjoint.analysis
from flexjoint import (
    ControllerSpec,
    Disturbance,
    PlantParams,
    Randomization,
    Reference,
    Scenario,
    SimConfig,
    load_gains,
    paper_preset,
    simulate,
    simulate_batch,
)
from flexjoint.app import bench
from flexjoint.app.tune import TuneJob, TuneRequest
from flexjoint.cli import main
from flexjoint.controllers import CONTROLLERS
from flexjoint.errors import ConfigError, ParameterError
from flexjoint.families import controller_family
from flexjoint.scenarios import scenario_table
from flexjoint.tuning import controller_parameters, default_space, load_study, run_study

CHOICES = {"ref_kind": "step", "dist_kind": "none", "dist_redraw": "euler", "integrator": "euler"}


def form(controller: str, values: dict | None = None, fields: dict | None = None, **choices: str):
    vals = bench.controller_controls(controller).defaults() if values is None else values
    return bench.parse_form(controller, vals, fields or {}, {**CHOICES, **choices})


def cli_cost(capsys: pytest.CaptureFixture[str], tmp_path: Path, controller: str, values: dict, *extra: str) -> dict:
    gains = tmp_path / f"{controller}.toml"
    gains.write_text(bench.gains_toml(controller, values), encoding="utf-8")
    assert main(["simulate", "--controller", controller, "--gains", str(gains), "--json", *extra]) == 0
    return json.loads(capsys.readouterr().out)


# --------------------------------------------------------------------------- controls


@pytest.mark.parametrize("controller", CONTROLLERS)
def test_controls_come_from_the_family_parameters_tuning_box_and_published_gains(controller: str) -> None:
    c = bench.controller_controls(controller)
    assert c.names == controller_parameters(controller)
    space = default_space(controller)
    published = paper_preset(controller).flat()
    for p in c.parameters:
        lo, hi = space.bounds[p.name]
        assert p.default == published[p.name]
        assert p.lower == min(lo, p.default) and p.upper == max(hi, p.default)
        assert p.step is not None and p.step <= (p.upper - p.lower) / bench.SLIDER_POSITIONS < 10 * p.step
        assert math.log10(p.step) == round(math.log10(p.step))
    assert c.tunable and c.defaults_label == "published gains"


@pytest.mark.parametrize("controller", [n for n in bench.bench_controllers() if not n.startswith(("user", "test"))])
def test_every_registered_controller_gets_controls_that_simulate(controller: str) -> None:
    c = bench.controller_controls(controller)
    assert c.names and set(c.names) <= set(controller_family(controller).param_names)
    for p in c.parameters:
        assert p.parse(p.default) == p.default
        assert not p.has_slider or p.lower <= p.default <= p.upper  # type: ignore[operator]
    run = bench.run_bench(bench.BenchSettings(controller, c.defaults(), config=SimConfig(duration=1.0)),
                          stability=False)
    assert run.trajectory.t_control.size >= 1


def test_a_family_without_tuning_box_or_defaults_gets_text_boxes_at_zero() -> None:
    from flexjoint import UserLaw

    law = UserLaw(lambda x, r, p: p[0] * (r[0] - x[0]), param_names=("gain",), name="test:app-law")
    c = bench.controller_controls(law.name)
    assert c.names == ("gain",) and not c.tunable and "no tuning box" in c.note
    (p,) = c.parameters
    assert not p.has_slider and p.default == 0.0
    assert p.parse("3.5") == 3.5
    with pytest.raises(ConfigError, match="gains-file"):
        bench.gains_toml(law.name, {"gain": 1.0})


@settings(max_examples=60, deadline=None)
@given(st.floats(allow_nan=False, allow_infinity=False, min_value=-1e6, max_value=1e6))
def test_a_slider_position_is_its_value_on_the_grid(x: float) -> None:
    p = bench.ParameterControl("kp1", 1.0, -1e6, 1e6, 0.01)
    assert p.from_slider(x) == round(x, 2)
    assert p.parse(repr(x)) == x


# --------------------------------------------------------------------------- numbers from the page


@pytest.mark.parametrize(("text", "needle"), [
    ("nan", "NaN is not a value"), ("NaN", "NaN is not a value"), ("abc", "'abc' is not a number"),
    ("", "give a number"), ("inf", "must be finite"), ("-inf", "must be finite"), ("1e400", "must be finite"),
    ("200", "outside [0, 150]"), ("-0.5", "outside [0, 150]"), (True, "give a number"), ("1" * 80, "not a number"),
])
def test_bad_numbers_are_refused_with_a_message(text: object, needle: str) -> None:
    with pytest.raises(ParameterError, match=needle.replace("[", r"\[").replace("]", r"\]")):
        bench.parse_real("kp1", text, lower=0.0, upper=150.0)


@settings(max_examples=200, deadline=None)
@given(st.text(max_size=30))
def test_any_text_is_a_number_or_a_parameter_error(text: str) -> None:
    try:
        v = bench.parse_real("x", text)
    except ParameterError:
        return
    assert math.isfinite(v) and v == float(text.strip())


@settings(max_examples=100, deadline=None)
@given(st.dictionaries(st.sampled_from([f.key for f in bench.FIELDS]), st.text(max_size=12), max_size=8),
       st.sampled_from(bench.REFERENCE_KINDS), st.sampled_from(bench.CHOICES["dist_kind"]))
def test_any_page_input_gives_settings_or_messages_never_an_exception(fields: dict, ref: str, dist: str) -> None:
    res = form("pd-pd", fields=fields, ref_kind=ref, dist_kind=dist)
    assert (res.settings is None) == bool(res.errors)
    assert set(res.errors) <= {f.key for f in bench.FIELDS}


def test_fields_that_do_not_apply_are_not_read() -> None:
    res = form("pd-pd", fields={"ref_period": "nan", "dist_width": "x", "ref_omega": "?"})
    assert res.errors == {} and res.settings is not None
    res = form("pd-pd", fields={"ref_period": "nan"}, ref_kind="square")
    assert "ref_period" in res.errors and res.settings is None


def test_invalid_gain_choice_and_controller_are_reported_by_name() -> None:
    vals = bench.controller_controls("pd-pd").defaults()
    res = bench.parse_form("pd-pd", {**vals, "kd1": "nan"}, {"seed": "-1", "delay": "200"},
                           {**CHOICES, "integrator": "midpoint"})
    assert set(res.errors) == {"kd1", "seed", "delay", "integrator"}
    assert "NaN" in res.errors["kd1"] and "outside [0, 199]" in res.errors["delay"]
    assert "controller" in bench.parse_form("no-such", {}, {}, CHOICES).errors


def test_the_form_builds_the_settings_a_user_would_build_by_hand() -> None:
    fields = {"ref_amplitude": "0.7", "ref_omega": "2", "ref_phase": "0.1", "dist_amplitude": "4", "seed": "12",
              "duration": "5", "torque_limit": "150", "slew_limit": "", "noise_x1": "0.001", "noise_x2": "0.01",
              "quantization": "0.0015", "delay": "1", "spread": "10", "model_m": "1.2", "model_k": "0.9"}
    s = form("fuzzy-pd", fields=fields, ref_kind="sine", dist_kind="uniform", integrator="rk4").settings
    assert s is not None
    assert s.reference == Reference("sine", amplitude=0.7, omega=2.0, phase=0.1)
    assert s.disturbance == Disturbance("uniform", amplitude=4.0)
    assert s.seed == 12 and s.config == SimConfig(duration=5.0, integrator="rk4")
    assert s.scenario == Scenario(torque_limit=150.0, sensor_noise=(0.001, 0.01, 0.0, 0.0), quantization=0.0015,
                                  delay=1, model_scale={"m": 1.2, "k": 0.9}, randomize=Randomization.percent(10))
    assert s.set_point == 0.0
    step = form("pd-pd", fields={"ref_amplitude": "0.4", "duration": "20"}).settings
    assert step is not None and step.reference == Reference("step", amplitude=0.4, switch_time=20.0)
    assert step.set_point == 0.4 and step.scenario.is_ideal


@pytest.mark.parametrize("name", list(scenario_table()))
def test_presets_fill_the_fields_with_the_named_scenario(name: str) -> None:
    filled = bench.preset_fields(name)
    kind = filled.pop("dist_kind", "none")
    s = form("pd-pd", fields=filled, dist_kind=kind).settings
    assert s is not None
    want = scenario_table()[name]
    for attr in ("torque_limit", "slew_limit", "sensor_noise", "quantization", "delay", "randomize"):
        assert getattr(s.scenario, attr) == getattr(want, attr), attr
    assert dict(s.scenario.model_scale or {}) == dict(want.model_scale or {})
    if want.disturbance is not None:
        assert s.disturbance == want.disturbance


# --------------------------------------------------------------------------- one redraw


@pytest.mark.parametrize(("controller", "fields", "choices", "argv"), [
    ("pd-pd", {}, {}, []),
    ("fuzzy-fuzzy", {"ref_amplitude": "0.5"}, {}, ["--ref-amplitude", "0.5"]),
    ("fuzzy-pd", {"ref_omega": "2", "dist_amplitude": "5", "seed": "3"},
     {"ref_kind": "sine", "dist_kind": "uniform", "integrator": "rk4"},
     ["--reference", "sine", "--ref-frequency", "2", "--disturbance", "uniform", "--amplitude", "5", "--seed", "3",
      "--integrator", "rk4"]),
    ("pd-fuzzy", {"ref_period": "3", "duration": "6", "dist_amplitude": "2"},
     {"ref_kind": "square", "dist_kind": "step"},
     ["--reference", "square", "--ref-period", "3", "--duration", "6", "--disturbance", "step", "--amplitude", "2"]),
])
def test_the_bench_cost_is_what_flexjoint_simulate_prints(capsys: pytest.CaptureFixture[str], tmp_path: Path,
                                                         controller: str, fields: dict, choices: dict,
                                                         argv: list[str]) -> None:
    vals = bench.controller_controls(controller).defaults()
    vals[next(iter(vals))] *= 1.1  # not only the published gains
    s = form(controller, vals, fields, **choices).settings
    assert s is not None
    run = bench.run_bench(s)
    data = cli_cost(capsys, tmp_path, controller, vals, *argv)
    m = run.trajectory.metrics
    assert data["cost"] == m.cost and data["peak_torque"] == m.peak_torque
    assert data["overshoot_pct"] == m.overshoot_pct and data["settling_time_s"] == m.settling_time_s


def test_real_machine_effects_reach_the_simulation() -> None:
    fields = {"torque_limit": "60", "noise_x1": "0.002", "delay": "1", "model_I_m": "1.3", "spread": "15",
              "seed": "5"}
    s = form("fuzzy-fuzzy", fields=fields).settings
    assert s is not None
    run = bench.run_bench(s)
    want = Scenario(torque_limit=60.0, sensor_noise=(0.002, 0.0, 0.0, 0.0), delay=1, model_scale={"I_m": 1.3},
                    randomize=Randomization.percent(15))
    ref = simulate_batch(paper_preset("fuzzy-fuzzy"), seeds=5, scenario=want, reference=Reference(switch_time=10.0),
                         record=True)
    assert run.trajectory.cost == float(ref.cost[0])
    assert np.max(np.abs(run.trajectory.u)) <= 60.0
    ideal = bench.run_bench(form("fuzzy-fuzzy").settings)
    assert ideal.trajectory.cost != run.trajectory.cost
    assert run.stability.note and not ideal.stability.note


def _fd_radius(controller: str, values: dict, set_point: float, integrator: str, eps: float = 1e-6) -> float:
    """Spectral radius of the simulator's one-control-period map by central finite differences."""
    p = PlantParams()
    x_eq = np.array([set_point, 0.0, set_point + p.m * p.g * p.l * math.cos(set_point) / p.k, 0.0])
    cfg = SimConfig(duration=0.05, integrator=integrator)
    spec = ControllerSpec.from_flat(controller, values)
    ref = Reference("step", amplitude=set_point, switch_time=math.inf)
    cols = []
    for i in range(4):
        ends = []
        for sign in (1.0, -1.0):
            x0 = x_eq.copy()
            x0[i] += sign * eps
            ends.append(simulate(spec, reference=ref, x0=x0, config=cfg).states[-1])
        cols.append((ends[0] - ends[1]) / (2 * eps))
    return float(np.max(np.abs(np.linalg.eigvals(np.column_stack(cols)))))


@pytest.mark.parametrize(("controller", "integrator", "amplitude"), [
    ("pd-pd", "euler", "1"), ("fuzzy-fuzzy", "euler", "0.6"), ("fuzzy-pd", "exact", "1"),
])
def test_the_stability_verdict_is_the_finite_difference_spectral_radius(controller: str, integrator: str,
                                                                       amplitude: str) -> None:
    s = form(controller, fields={"ref_amplitude": amplitude}, integrator=integrator).settings
    assert s is not None
    v = bench.stability_verdict(s)
    disc = "zoh" if integrator == "exact" else integrator
    assert set(v.radius) == {disc, "zoh"}
    rho = _fd_radius(controller, s.values, float(amplitude), integrator)
    assert v.radius[disc] == pytest.approx(rho, rel=1e-5)
    assert v.status == "stable" and v.label == "STABLE"


def test_verdicts_for_unstable_gains_and_controllers_without_analysis() -> None:
    s = form("single-pd").settings
    assert s is not None
    v = bench.stability_verdict(s)
    assert v.status == "unstable" and all(r > 1 for r in v.radius.values())
    from flexjoint import UserLaw

    law = UserLaw(lambda x, r, p: p[0] * (r[0] - x[0]), param_names=("gain",), name="test:app-law-2")
    s = bench.BenchSettings(law.name, {"gain": 1.0})
    assert bench.stability_verdict(s).status == "unavailable"


def test_certificate_is_used_where_it_exists(monkeypatch: pytest.MonkeyPatch) -> None:
    s = form("fuzzy-fuzzy").settings
    assert s is not None
    monkeypatch.delattr(flexjoint.analysis, "certify", raising=False)
    assert not bench.certificate_available()
    assert bench.certificate_verdict(s).status == "unavailable"
    calls = []

    def certify(spec, plant, set_point, discretization, *, config=None, region=True, grid=True):
        calls.append((spec, plant, set_point, discretization, config, region, grid))
        ok = spec.kp1 > 50
        res = types.SimpleNamespace(certified=ok, decay_rate=2.5 if ok else None, contraction=0.88 if ok else None,
                                    reason="" if ok else "LMI infeasible")
        return types.SimpleNamespace(results={discretization: res})

    monkeypatch.setattr(flexjoint.analysis, "certify", certify, raising=False)
    assert bench.certificate_available()
    v = bench.certificate_verdict(s)
    assert v.status == "certified" and "contraction 0.8800" in v.text and "2.5 1/s" in v.text
    spec, plant, sp, disc, cfg, region, grid = calls[-1]
    assert spec == ControllerSpec.from_flat("fuzzy-fuzzy", s.values) and plant == s.plant
    assert sp == 1.0 and disc == "euler" and cfg == s.config
    assert region is False and grid is False
    low = s.replace_values("fuzzy-fuzzy", {**s.values, "kp1": 10.0})
    assert bench.certificate_verdict(low).status == "not certified"

    def refuse(*a, **k):
        raise ConfigError("install flexjoint[certify]")

    monkeypatch.setattr(flexjoint.analysis, "certify", refuse)
    assert bench.certificate_verdict(s) == bench.CertificateVerdict("unavailable", "install flexjoint[certify]")


# --------------------------------------------------------------------------- files


def test_exported_gains_read_back_as_the_same_controller(tmp_path: Path) -> None:
    for controller in ("pd-pd", "fuzzy-fuzzy", "single-pd", "pd-fuzzy"):
        vals = {k: v * 1.05 for k, v in bench.controller_controls(controller).defaults().items()}
        path = bench.write_new_file(tmp_path, f"{controller}.toml", bench.gains_toml(controller, vals))
        assert load_gains(path, controller) == ControllerSpec.from_flat(controller, vals)


@pytest.mark.parametrize("text", ["../x", "/etc/passwd", ".hidden", "a b", "a/b", "", "  ", "x\x00y", "é.toml",
                                  "a..b", None, 3])
def test_only_plain_file_names_are_accepted(text: object) -> None:
    with pytest.raises(ConfigError):
        bench.file_name(text, ".toml", "gains file")


@settings(max_examples=200, deadline=None)
@given(st.text(max_size=40))
def test_an_accepted_file_name_stays_in_its_folder(text: str) -> None:
    try:
        name = bench.file_name(text, ".db", "study")
    except ConfigError:
        return
    assert name.endswith(".db") and "/" not in name and not name.startswith(".") and ".." not in name
    assert os.path.basename(name) == name


def test_files_are_never_overwritten_unless_asked(tmp_path: Path) -> None:
    target = bench.write_new_file(tmp_path, "g.toml", "a = 1\n")
    with pytest.raises(ConfigError, match="already exists"):
        bench.write_new_file(tmp_path, "g.toml", "a = 2\n")
    assert target.read_text() == "a = 1\n"
    bench.write_new_file(tmp_path, "g.toml", "a = 3\n", overwrite=True)
    assert target.read_text() == "a = 3\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["g.toml"]  # no temporary file left
    with pytest.raises(ConfigError, match="cannot write"):
        bench.write_new_file(tmp_path / "missing", "g.toml", "a = 1\n")


def test_free_names_skip_existing_files_and_study_companions(tmp_path: Path) -> None:
    assert bench.free_name(tmp_path, "s", ".db") == "s.db"
    (tmp_path / "s.db").write_text("")
    (tmp_path / "s-2.db.lock").write_text("")
    assert bench.free_name(tmp_path, "s", ".db", ("-wal", "-shm", ".lock")) == "s-3.db"


# --------------------------------------------------------------------------- the Tune button


def _tune_parser() -> argparse.ArgumentParser:
    from flexjoint.tuning.cli import add_tune_arguments

    p = argparse.ArgumentParser()
    add_tune_arguments(p)
    return p


@pytest.mark.parametrize(("ref", "dist"), [
    (Reference("step", amplitude=0.5, switch_time=10.0), Disturbance("none")),
    (Reference("step", switch_time=math.inf), Disturbance("uniform", amplitude=3.0, redraw="control")),
    (Reference("sine", amplitude=0.8, omega=2.0, phase=0.25), Disturbance("sine", amplitude=2.0)),
    (Reference("square", period=3.0), Disturbance("pulse", amplitude=5.0)),
])
def test_the_tune_command_is_flexjoint_tune_of_the_bench_settings(tmp_path: Path, ref: Reference,
                                                                  dist: Disturbance) -> None:
    from flexjoint._cliargs import disturbance_from_args, reference_from_args

    req = TuneRequest("pd-pd", tmp_path / "s.db", 7, 3, ref, dist)
    argv = req.argv()
    assert argv[0] == "tune"
    args = _tune_parser().parse_args(argv[1:])
    assert reference_from_args(args) == ref and disturbance_from_args(args) == dist
    assert (args.controller, args.budget, args.seed, args.study, args.json) == ("pd-pd", 7, 3, str(req.study), True)
    assert req.command_line().startswith("flexjoint tune --controller pd-pd")


def test_settings_flexjoint_tune_cannot_express_are_refused(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="low value"):
        TuneRequest("pd-pd", tmp_path / "s.db", 5, 0, Reference("square", low=-0.5), Disturbance())
    with pytest.raises(ConfigError, match="onset"):
        TuneRequest("pd-pd", tmp_path / "s.db", 5, 0, Reference(), Disturbance("step", t0=2.0))
    with pytest.raises(ConfigError, match="budget"):
        TuneRequest("pd-pd", tmp_path / "s.db", 0, 0, Reference(), Disturbance())


def _until(predicate, timeout: float) -> bool:
    tick = threading.Event()
    for _ in range(int(timeout / 0.05)):
        if predicate():
            return True
        tick.wait(0.05)
    return predicate()


def test_a_tune_job_runs_flexjoint_tune_and_stores_the_study(tmp_path: Path) -> None:
    ref = Reference("step", switch_time=10.0)
    req = TuneRequest("pd-pd", tmp_path / "s.db", 5, 4, ref, Disturbance())
    job = TuneJob()
    first = job.start(req)
    assert first.state == "running" and first.command == req.command_line()
    with pytest.raises(ConfigError, match="already running"):
        job.start(req)
    assert job.wait(240)
    p = job.progress()
    assert p.state == "done", p.message
    assert p.episodes == 5 and len(p.best_so_far) == 5
    stored = load_study(req.study)
    same = run_study(default_space("pd-pd"), None, seed=4, budget=5, reference=ref)
    assert stored.best_params == same.best_params == p.best_params
    assert p.best_cost == same.best_cost
    np.testing.assert_array_equal(stored.cost, same.cost)


def test_a_failing_tune_reports_flexjoint_tunes_error(tmp_path: Path) -> None:
    (tmp_path / "s.db").write_text("not a study")
    job = TuneJob()
    job.start(TuneRequest("pd-pd", tmp_path / "s.db", 3, 0, Reference(), Disturbance()))
    assert job.wait(240)
    p = job.progress()
    assert p.state == "failed" and "not a flexjoint study" in p.message
    assert (tmp_path / "s.db").read_text() == "not a study"


@pytest.mark.slow
def test_cancel_saves_the_episodes_and_tune_resumes(tmp_path: Path) -> None:
    req = TuneRequest("pd-pd", tmp_path / "s.db", 300, 0, Reference(), Disturbance())
    job = TuneJob()
    job.start(req)
    assert _until(lambda: job.progress().episodes >= 3, 240)
    job.cancel()
    assert job.wait(60)
    p = job.progress()
    assert p.state == "cancelled" and "resume" in p.message
    done = load_study(req.study).episodes
    assert 3 <= done < 300
    job.start(req)
    assert job.progress().message.startswith("resuming")
    assert _until(lambda: job.progress().episodes > done, 240)
    job.stop()
    assert job.progress().state == "cancelled"
    assert load_study(req.study).episodes > done


def test_flexjoint_app_without_the_extra_exits_2_with_the_install_command(
        monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]) -> None:
    import sys

    monkeypatch.setitem(sys.modules, "dash", None)  # as if Dash were not installed
    assert main(["app", "--no-browser", "--port", "0"]) == 2
    err = capsys.readouterr().err
    assert err.strip() == "flexjoint: error: flexjoint app needs Dash: pip install 'flexjoint[app]'"
    from flexjoint.app import create_app

    with pytest.raises(ConfigError, match=r"flexjoint\[app\]"):
        create_app()


# --------------------------------------------------------------------------- figures


def _decode(arr: dict) -> np.ndarray:
    import base64

    assert arr["dtype"] == "f4"
    return np.frombuffer(base64.b64decode(arr["bdata"]), dtype="<f4")


def test_the_response_figure_draws_the_trajectory_in_five_panels() -> None:
    from flexjoint.app.figures import ROWS, response_figure

    ff = bench.run_bench(form("fuzzy-fuzzy").settings).trajectory
    pd = bench.run_bench(form("pd-pd").settings).trajectory
    fig = response_figure(ff, pd, "pinned pd-pd")
    by_name = {t["name"]: t for t in fig["data"]}
    np.testing.assert_array_equal(_decode(by_name["x1"]["y"]), ff.x1.astype(np.float32))
    np.testing.assert_array_equal(_decode(by_name["x1"]["x"]), ff.t.astype(np.float32))
    np.testing.assert_array_equal(_decode(by_name["u (applied)"]["y"]), ff.u.astype(np.float32))
    np.testing.assert_array_equal(_decode(by_name["pinned pd-pd: x1"]["y"]), pd.x1.astype(np.float32))
    assert {t["name"] for t in fig["data"] if t["yaxis"] == "y5"} == {"dkp1", "dkd1", "dkp2", "dkd2"}
    assert by_name["e1"]["line"]["shape"] == "hv" and "shape" not in by_name["x1"]["line"]
    assert sum(k.startswith("yaxis") for k in fig["layout"]) == len(ROWS) == 5
    # pd-pd has no regulator: the panel stays (with its time axis), with a note instead of four zero lines
    alone = response_figure(pd)
    assert [t["name"] for t in alone["data"] if t["yaxis"] == "y5"] == ["0"]
    assert "no regulator in use" in alone["layout"]["annotations"][0]["text"]
    diverged = response_figure(bench.run_bench(form("single-pd").settings).trajectory)
    assert any("DIVERGED" in a["text"] for a in diverged["layout"]["annotations"])
    json.dumps(fig)  # plain JSON, as the page receives it
