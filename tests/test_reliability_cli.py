"""Reliability of the command line (issue 7): a data-driven corpus of bad input.

Every case runs ``flexjoint.cli.main(argv)`` in a scratch directory (also the working
directory) and checks the contract of SPEC.md §8 for bad input:

* exit status 2;
* nothing on standard output;
* exactly one line on standard error, starting ``flexjoint: error:``, containing a
  substring that names the problem, and no traceback;
* nothing written or overwritten: the scratch directory (files, their bytes, and
  sub-directories) is identical before and after.

A few cases also run through a real ``python -m flexjoint`` subprocess.
``tests/test_cli.py`` already covers the basic ``simulate`` cases; this corpus extends
them to files, ``analyze``, ``tune`` and ``reproduce``. See ``docs/reliability.md``.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from flexjoint.cli import main

SRC = Path(__file__).resolve().parents[1] / "src"
PDPD = "kp1 = 1.0\nkd1 = 2.0\nkp2 = 3.0\nkd2 = 4.0\n"
FLR = "[flr1]\nkp = [1.0, -1.0]\nkd = [0.5, -0.5]\n[flr2]\nkp = [2.0, -2.0]\nkd = [0.1, -0.1]\n"
IS_ROOT = hasattr(os, "geteuid") and os.geteuid() == 0

#: Files every case may use, relative to the scratch directory (text or bytes).
FILES: dict[str, str | bytes] = {
    "pdpd.toml": PDPD,
    "fuzzy.toml": PDPD + FLR,
    "unknown_key.toml": PDPD + "ki = 1.0\n",
    "unknown_flr_key.toml": PDPD + FLR.replace("[flr2]", "ki = [1.0, 2.0]\n[flr2]"),
    "malformed.toml": "kp1 = [1\n",
    "duplicate.toml": PDPD + "kp1 = 5.0\n",
    "latin1.toml": "kp1 = 1.0 # réglage\n".encode("latin-1"),
    "utf16.toml": PDPD.encode("utf-16"),
    "wrong_type.toml": PDPD.replace("kp1 = 1.0", 'kp1 = "fast"'),
    "bool_gain.toml": PDPD.replace("kp1 = 1.0", "kp1 = true"),
    "nan_gain.toml": PDPD.replace("kd2 = 4.0", "kd2 = nan"),
    "inf_gain.toml": PDPD.replace("kp2 = 3.0", "kp2 = -inf"),
    "overflow_gain.toml": PDPD.replace("kp2 = 3.0", "kp2 = 1e999"),
    "flr_scalar.toml": PDPD + "flr1 = 3.0\n",
    "flr_short.toml": PDPD + FLR.replace("kp = [1.0, -1.0]", "kp = [1.0]"),
    "flr_strings.toml": PDPD + FLR.replace("kp = [2.0, -2.0]", 'kp = ["a", "b"]'),
    "flr_table.toml": PDPD + FLR.replace("kp = [1.0, -1.0]", "kp = {l = 1.0, u = -1.0}"),
    "huge_int.toml": PDPD.replace("kp1 = 1.0", "kp1 = 1" + "0" * 400),
    "huge_gain.toml": "kp1 = 1e200\nkd1 = 1e200\nkp2 = 1e200\nkd2 = 1e200\n",
    "single_kp0.toml": "kp = 0.0\nkd = 1.0\n",
    "include.toml": PDPD + 'include = "/etc/passwd"\n',
    "empty.toml": "",
    "pickle.toml": b"\x80\x04\x95\x10\x00\x00\x00\x00\x00\x00\x00}\x94\x8c\x03kp1\x94K\x01s.",
    "keep.txt": "keep me\n",
    "not_a_study.db": "this is not a SQLite database\n",
    "truncated.db": b"SQLite format 3\x00" + b"\x00" * 84,
}
DIRS = ("adir", "adir/inner")

#: (id, argv, substring of the error line). ``{d}`` is the scratch directory.
CASES: list[tuple[str, list[str], str]] = [
    # ---- simulate: gains files
    ("sim-gains-directory", ["simulate", "--gains", "{d}/adir"], "is a directory"),
    ("sim-gains-under-file", ["simulate", "--gains", "{d}/keep.txt/g.toml"], "cannot read gains file"),
    ("sim-gains-latin1", ["simulate", "--controller", "pd-pd", "--gains", "{d}/latin1.toml"], "not UTF-8"),
    ("sim-gains-utf16", ["simulate", "--controller", "pd-pd", "--gains", "{d}/utf16.toml"], "not UTF-8"),
    ("sim-gains-duplicate", ["simulate", "--controller", "pd-pd", "--gains", "{d}/duplicate.toml"],
     "not valid TOML"),
    ("sim-gains-pickle", ["simulate", "--controller", "pd-pd", "--gains", "{d}/pickle.toml"], "gains file"),
    ("sim-gains-empty", ["simulate", "--controller", "pd-pd", "--gains", "{d}/empty.toml"], "needs kp1"),
    ("sim-gains-unknown-flr-key", ["simulate", "--gains", "{d}/unknown_flr_key.toml"], "'ki'"),
    ("sim-gains-include", ["simulate", "--controller", "pd-pd", "--gains", "{d}/include.toml"],
     "unknown key(s) 'include'"),
    ("sim-gains-bool", ["simulate", "--controller", "pd-pd", "--gains", "{d}/bool_gain.toml"],
     "must be a number"),
    ("sim-gains-inf", ["simulate", "--controller", "pd-pd", "--gains", "{d}/inf_gain.toml"], "finite"),
    ("sim-gains-overflow", ["simulate", "--controller", "pd-pd", "--gains", "{d}/overflow_gain.toml"], "finite"),
    ("sim-gains-flr-scalar", ["simulate", "--controller", "fuzzy-pd", "--gains", "{d}/flr_scalar.toml"], "flr1"),
    ("sim-gains-flr-strings", ["simulate", "--controller", "pd-fuzzy", "--gains", "{d}/flr_strings.toml"],
     "must be a number"),
    ("sim-single-needs-kp", ["simulate", "--controller", "single-pd", "--gains", "{d}/pdpd.toml"],
     "needs kp, kd"),
    ("sim-fuzzy-needs-flr", ["simulate", "--controller", "fuzzy-fuzzy", "--gains", "{d}/pdpd.toml"],
     "needs flr1, flr2"),
    # ---- simulate: values
    ("sim-seed-too-large", ["simulate", "--seed", "9223372036854775808"], "[0, 2**63 - 1]"),
    ("sim-seed-fraction", ["simulate", "--seed", "1.5"], "invalid int"),
    ("sim-duration-zero", ["simulate", "--duration", "0"], "duration must be positive"),
    ("sim-duration-inf", ["simulate", "--duration", "inf"], "duration must be finite"),
    ("sim-duration-not-multiple", ["simulate", "--duration", "0.07"], "whole number of control periods"),
    ("sim-control-period-zero", ["simulate", "--control-period", "0"], "control_period must be positive"),
    ("sim-dt-negative", ["simulate", "--dt", "-0.005"], "dt must be positive"),
    ("sim-amplitude-inf", ["simulate", "--disturbance", "uniform", "--amplitude", "inf"], "amplitude"),
    ("sim-amplitude-nan", ["simulate", "--disturbance", "uniform", "--amplitude", "nan"], "amplitude"),
    ("sim-x0-overflow", ["simulate", "--x0", "1e400", "0", "0", "0"], "x0 must be finite"),
    ("sim-x0-too-few", ["simulate", "--x0", "1", "2"], "expected 4 arguments"),
    ("sim-integrator", ["simulate", "--integrator", "rk45"], "invalid choice: 'rk45'"),
    ("sim-redraw", ["simulate", "--redraw", "never"], "invalid choice: 'never'"),
    ("sim-extra-positional", ["simulate", "extra"], "unrecognized arguments: extra"),
    ("sim-missing-value", ["simulate", "--controller"], "expected one argument"),
    # ---- simulate: output paths (the bad gains file must not create the output directory)
    ("sim-output-under-file", ["simulate", "--output", "{d}/keep.txt/run"], "cannot write to output directory"),
    ("sim-bad-gains-no-output-dir", ["simulate", "--gains", "{d}/malformed.toml", "--output", "{d}/new_run"],
     "not valid TOML"),
    # ---- analyze
    ("ana-controller", ["analyze", "--controller", "lqr"], "invalid choice: 'lqr'"),
    ("ana-gains-missing", ["analyze", "--gains", "{d}/missing.toml"], "not found"),
    ("ana-gains-malformed", ["analyze", "--gains", "{d}/malformed.toml"], "not valid TOML"),
    ("ana-gains-unknown-key", ["analyze", "--gains", "{d}/unknown_key.toml"], "unknown key(s) 'ki'"),
    ("ana-gains-wrong-type", ["analyze", "--gains", "{d}/wrong_type.toml"], "must be a number"),
    ("ana-gains-nan", ["analyze", "--gains", "{d}/nan_gain.toml"], "kd2 must be finite"),
    ("ana-gains-flr-short", ["analyze", "--controller", "fuzzy-fuzzy", "--gains", "{d}/flr_short.toml"], "pair"),
    ("ana-gains-directory", ["analyze", "--gains", "{d}"], "is a directory"),
    ("ana-set-point-nan", ["analyze", "--set-point", "nan"], "--set-point must be finite"),
    ("ana-set-point-overflow", ["analyze", "--set-point", "1e400"], "--set-point must be finite"),
    ("ana-set-point-text", ["analyze", "--set-point", "one"], "invalid float value: 'one'"),
    ("ana-single-kp0", ["analyze", "--controller", "single-pd", "--gains", "{d}/single_kp0.toml"], "kp > 0"),
    ("ana-fuzzy-needs-flr", ["analyze", "--controller", "pd-fuzzy", "--gains", "{d}/pdpd.toml"], "needs flr2"),
    ("ana-unknown-option", ["analyze", "--output", "{d}/x"], "unrecognized arguments"),
    # ---- reproduce (all rejected before any tuning starts)
    ("rep-seed-negative", ["reproduce", "--output", "{d}/res", "--seed", "-1"], "--seed"),
    ("rep-seed-too-large", ["reproduce", "--output", "{d}/res", "--seed", str(2**63)], "2**63 - 1"),
    ("rep-budget-zero", ["reproduce", "--output", "{d}/res", "--budget", "0"], "budget must be a positive integer"),
    ("rep-budget-negative", ["reproduce", "--output", "{d}/res", "--budget", "-5"], "budget"),
    ("rep-eval-seeds-zero", ["reproduce", "--output", "{d}/res", "--eval-seeds", "0"], "eval_seeds"),
    ("rep-output-is-file", ["reproduce", "--output", "{d}/keep.txt"], "not a directory"),
    ("rep-output-under-file", ["reproduce", "--output", "{d}/keep.txt/res"], "cannot write to output directory"),
    ("rep-tuning-disturbance", ["reproduce", "--output", "{d}/res", "--tuning-disturbance", "gauss"],
     "invalid choice: 'gauss'"),
    ("rep-budget-text", ["reproduce", "--output", "{d}/res", "--budget", "many"], "invalid int value"),
    # ---- top level
    ("top-unknown-command", ["optimize"], "invalid choice: 'optimize'"),
    ("top-no-command", [], "required"),
]

#: Cases that expose bugs in src: (id, argv, substring, precise reason).
CASES_XFAIL: list[tuple[str, list[str], str, str]] = [
    ("sim-gains-huge-int", ["simulate", "--controller", "pd-pd", "--gains", "{d}/huge_int.toml"], "kp1",
     "_validate.as_real: float() of the TOML integer 10**400 raises OverflowError, uncaught by load_gains "
     "and main(): traceback instead of exit 2"),
    ("sim-gains-flr-table", ["simulate", "--controller", "fuzzy-fuzzy", "--gains", "{d}/flr_table.toml"], "pair",
     "controllers.FLRBounds.__post_init__: 'kp = {l = 1.0, u = -1.0}' passes len()==2 and pair[0] raises "
     "KeyError(0): traceback instead of exit 2"),
    ("sim-dt-tiny", ["simulate", "--dt", "1e-300"], "dt",
     "simulate.simulate_batch: --dt 1e-300 passes SimConfig validation; allocating 1e301 steps raises a bare "
     "numpy ValueError('Maximum allowed dimension exceeded'): traceback instead of exit 2"),
    ("sim-duration-huge", ["simulate", "--duration", "1e300"], "duration",
     "simulate.simulate_batch: --duration 1e300 passes SimConfig validation; allocating 2e301 control steps "
     "raises a bare numpy ValueError('Maximum allowed dimension exceeded'): traceback instead of exit 2"),
    ("sim-seed-huge", ["simulate", "--seed", "1" + "0" * 30], "[0, 2**63 - 1]",
     "simulate._check_seeds: --seed 10**30 is reported as 'seeds must be integers, got object' (misleading; "
     "expected the range message 'seeds must lie in [0, 2**63 - 1]')"),
    ("sim-bad-seed-no-output-dir", ["simulate", "--seed", "-4", "--output", "{d}/new_run"], "seed",
     "cli._run_simulate: prepare_output_dir(--output) runs before the seed (and --x0) are validated inside "
     "simulate(), so a rejected run leaves an empty new_run/ directory behind"),
    ("ana-gains-huge", ["analyze", "--gains", "{d}/huge_gain.toml"], "gain",
     "analysis/linear.py transfer_function: gains of 1e200 overflow the denominator and np.roots raises a bare "
     "numpy.linalg.LinAlgError: traceback instead of a result or exit 2"),
]


def _snapshot(root: Path) -> dict[str, bytes | None]:
    """Every path under ``root`` with its bytes (``None`` for directories)."""
    out: dict[str, bytes | None] = {}
    for p in sorted(root.rglob("*")):
        rel = str(p.relative_to(root))
        out[rel] = None if p.is_dir() else p.read_bytes()
    return out


@pytest.fixture
def scratch(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """A scratch directory with the corpus files, also the working directory."""
    for d in DIRS:
        (tmp_path / d).mkdir(parents=True, exist_ok=True)
    for name, content in FILES.items():
        path = tmp_path / name
        if isinstance(content, bytes):
            path.write_bytes(content)
        else:
            path.write_text(content, encoding="utf-8")
    monkeypatch.chdir(tmp_path)
    return tmp_path


def _fill(argv: list[str], d: Path) -> list[str]:
    return [a.replace("{d}", str(d)) for a in argv]


def check_bad(argv: list[str], needle: str, root: Path, capsys: pytest.CaptureFixture[str]) -> str:
    """Run ``main(argv)`` and check the bad-input contract; return the error line."""
    before = _snapshot(root)
    rc = main(argv)
    captured = capsys.readouterr()
    assert rc == 2, (rc, captured.err)
    assert captured.out == ""
    err = captured.err
    assert err.endswith("\n") and err.count("\n") == 1, err
    assert err.startswith("flexjoint: error: ")
    assert "Traceback" not in err
    assert needle in err, err
    assert _snapshot(root) == before, "a failed command wrote or changed files"
    return err


@pytest.mark.parametrize(("case", "argv", "needle"), CASES, ids=[c[0] for c in CASES])
def test_bad_input(case: str, argv: list[str], needle: str, scratch: Path,
                   capsys: pytest.CaptureFixture[str]) -> None:
    check_bad(_fill(argv, scratch), needle, scratch, capsys)


@pytest.mark.filterwarnings("ignore::RuntimeWarning")
@pytest.mark.parametrize(
    ("case", "argv", "needle"),
    [pytest.param(*c[:3], marks=pytest.mark.xfail(strict=True, reason=c[3]), id=c[0]) for c in CASES_XFAIL],
)
def test_bad_input_known_bugs(case: str, argv: list[str], needle: str, scratch: Path,
                              capsys: pytest.CaptureFixture[str]) -> None:
    check_bad(_fill(argv, scratch), needle, scratch, capsys)


def test_corpus_is_large_enough() -> None:
    commands = {c[1][0] for c in CASES if c[1]}
    assert {"simulate", "analyze", "reproduce"} <= commands
    assert len(CASES) >= 30


@pytest.mark.skipif(IS_ROOT, reason="root can read and write regardless of permissions")
def test_unreadable_gains_and_unwritable_output(scratch: Path, capsys: pytest.CaptureFixture[str]) -> None:
    locked = scratch / "locked.toml"
    locked.write_text(PDPD, encoding="utf-8")
    locked.chmod(0)
    ro = scratch / "readonly"
    ro.mkdir()
    ro.chmod(0o555)
    try:
        check_bad(["simulate", "--controller", "pd-pd", "--gains", str(locked)], "cannot read gains file",
                  scratch / "adir", capsys)
        check_bad(["simulate", "--output", str(ro / "run")], "cannot write to output directory",
                  scratch / "adir", capsys)
        check_bad(["simulate", "--output", str(ro)], "cannot write to output directory", scratch / "adir", capsys)
        assert list(ro.iterdir()) == []
    finally:
        locked.chmod(0o644)
        ro.chmod(0o755)


def test_bad_input_has_no_side_effect_on_existing_output(scratch: Path,
                                                         capsys: pytest.CaptureFixture[str]) -> None:
    """A failing simulate into an existing output directory leaves its files untouched."""
    out = scratch / "adir"
    (out / "trajectory.csv").write_text("old results\n", encoding="utf-8")
    check_bad(["simulate", "--gains", str(scratch / "unknown_key.toml"), "--output", str(out)], "'ki'",
              scratch, capsys)
    assert (out / "trajectory.csv").read_text(encoding="utf-8") == "old results\n"


# ------------------------------------------------------------------ real subprocesses

def _run(args: list[str], cwd: Path) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, "PYTHONPATH": str(SRC)}
    return subprocess.run([sys.executable, "-m", "flexjoint", *args], capture_output=True, text=True, env=env,
                          cwd=cwd, check=False, timeout=300)


SUBPROCESS_CASES = [
    (["analyze", "--gains", "{d}/unknown_key.toml"], "unknown key(s) 'ki'"),
    (["simulate", "--seed", "-1", "--output", "{d}/out"], "seed"),
    (["reproduce", "--output", "{d}/keep.txt"], "not a directory"),
]


@pytest.mark.parametrize(("argv", "needle"), SUBPROCESS_CASES, ids=[c[0][0] for c in SUBPROCESS_CASES])
def test_bad_input_subprocess(argv: list[str], needle: str, scratch: Path) -> None:
    before = _snapshot(scratch)
    res = _run(_fill(argv, scratch), scratch)
    assert res.returncode == 2, res.stderr
    assert res.stdout == ""
    assert res.stderr.count("\n") == 1 and res.stderr.startswith("flexjoint: error: "), res.stderr
    assert needle in res.stderr and "Traceback" not in res.stderr
    assert _snapshot(scratch) == before


# ------------------------------------------------------------------ paths: only what the user named

def test_simulate_writes_only_inside_the_named_output(scratch: Path, capsys: pytest.CaptureFixture[str]) -> None:
    before = _snapshot(scratch)
    out = scratch / "adir" / "run"
    assert main(["simulate", "--controller", "pd-pd", "--output", str(out), "--json"]) == 0
    capsys.readouterr()
    after = _snapshot(scratch)
    new = sorted(set(after) - set(before))
    assert new and all(n == "adir/run" or n.startswith("adir/run/") for n in new), new
    assert {k: v for k, v in after.items() if k in before} == before


def test_analyze_writes_nothing(scratch: Path, capsys: pytest.CaptureFixture[str]) -> None:
    before = _snapshot(scratch)
    assert main(["analyze", "--gains", str(scratch / "fuzzy.toml"), "--controller", "fuzzy-fuzzy", "--json"]) == 0
    assert capsys.readouterr().out.startswith("{")
    assert _snapshot(scratch) == before


@pytest.mark.xfail(strict=True, reason=(
    "cli._run_simulate / simulate.Trajectory.to_csv: an existing symlink DIR/trajectory.csv -> a file outside "
    "DIR is followed and the outside file is overwritten (Path.open('w') follows symlinks); expected the "
    "link to be replaced or the run refused, never a write outside --output"))
def test_simulate_does_not_follow_symlinks_out_of_the_output(scratch: Path,
                                                             capsys: pytest.CaptureFixture[str]) -> None:
    out = scratch / "adir"
    victim = scratch / "keep.txt"
    (out / "trajectory.csv").symlink_to(victim)
    main(["simulate", "--controller", "pd-pd", "--output", str(out), "--json"])
    capsys.readouterr()
    assert victim.read_text(encoding="utf-8") == "keep me\n"
