"""Reliability of written outputs: write failures after the work, interrupted writes, links.

* ``simulate --output DIR`` writes its files under temporary names and renames them into
  place, ``manifest.json`` last: a failure or a Ctrl-C (a real SIGINT to a real process)
  leaves the earlier complete set, never a mix that looks complete.
* A file, a directory or a link in the way, a read-only folder, a full device, a file
  that cannot be replaced: exit 2, one line, nothing half-written.
* ``tune --export / --gains-out`` fail cleanly *after* the study ran: exit 2, one line,
  the study saved, no output left looking complete.

See ``docs/reliability.md`` §11.
"""

from __future__ import annotations

import contextlib
import errno
import os
import signal
import sqlite3
import subprocess
import sys
from pathlib import Path

import pytest

import flexjoint._output as output
from flexjoint._output import MANIFEST, verify_manifest
from flexjoint.cli import SIMULATE_FILES, main

SRC = Path(__file__).resolve().parents[1] / "src"
HANG_GUARD_S = 300.0
POLL_S = 0.002
TUNE = ["tune", "--controller", "pd-pd", "--tuner", "random", "--budget", "4", "--no-progress"]


def _snapshot(directory: Path) -> dict[str, bytes | None]:
    """Every entry of ``directory`` (hidden ones included) with its bytes (None for a directory)."""
    return {p.name: (None if p.is_dir() else p.read_bytes()) for p in sorted(directory.iterdir())}


def _one_error_line(capsys: pytest.CaptureFixture[str]) -> str:
    cap = capsys.readouterr()
    err = cap.err.strip()
    assert len(err.splitlines()) == 1, cap.err
    assert err.startswith("flexjoint: error: ") and "Traceback" not in err
    return err


@pytest.fixture
def earlier_run(tmp_path: Path) -> Path:
    out = tmp_path / "run"
    assert main(["simulate", "--controller", "fuzzy-fuzzy", "--output", str(out), "--json"]) == 0
    assert verify_manifest(out) is not None
    return out


# ------------------------------------------------------------------ simulate --output
@pytest.mark.parametrize("name", ["trajectory.csv", "run.json", "trajectory.svg", MANIFEST])
def test_a_directory_in_place_of_an_output_file(tmp_path: Path, name: str,
                                                capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "o2"
    (out / name).mkdir(parents=True)
    assert main(["simulate", "--output", str(out)]) == 2
    err = _one_error_line(capsys)
    assert f"{name}' is a directory" in err and "remove it or choose another --output directory" in err
    assert _snapshot(out) == {name: None}  # nothing written before or after it


def test_a_write_failure_leaves_the_earlier_set_complete(earlier_run: Path, monkeypatch: pytest.MonkeyPatch,
                                                         capsys: pytest.CaptureFixture[str]) -> None:
    from flexjoint.simulate import Trajectory

    before = _snapshot(earlier_run)
    capsys.readouterr()

    def failing(self: Trajectory, path: str | Path) -> Path:
        Path(path).write_text("t,x1\n0.0,", encoding="utf-8")  # half written, then the disk fails
        raise OSError(errno.EIO, "Input/output error")

    monkeypatch.setattr(Trajectory, "states_to_csv", failing)
    assert main(["simulate", "--controller", "pd-pd", "--output", str(earlier_run)]) == 2
    assert "Input/output error" in _one_error_line(capsys)
    assert _snapshot(earlier_run) == before
    assert verify_manifest(earlier_run) is not None


@pytest.mark.parametrize(("code", "needle"), [
    (errno.EROFS, "read-only"), (errno.ENOSPC, "disk is full"), (errno.EACCES, "no permission"),
])
def test_an_unwritable_output_folder_is_one_line(earlier_run: Path, monkeypatch: pytest.MonkeyPatch,
                                                 capsys: pytest.CaptureFixture[str], code: int,
                                                 needle: str) -> None:
    before = _snapshot(earlier_run)
    capsys.readouterr()

    def refuse(directory: Path, name: str) -> Path:
        raise OSError(code, os.strerror(code))

    monkeypatch.setattr(output, "_new_temp", refuse)
    assert main(["simulate", "--output", str(earlier_run)]) == 2
    assert needle in _one_error_line(capsys)
    assert _snapshot(earlier_run) == before


def test_a_read_only_output_folder(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "ro"
    out.mkdir()
    os.chmod(out, 0o555)
    try:
        try:
            (out / "probe").write_text("x")
        except PermissionError:
            pass
        else:
            pytest.skip("root writes into read-only folders")
        assert main(["simulate", "--output", str(out)]) == 2
        assert "no permission" in _one_error_line(capsys)
        assert list(out.iterdir()) == []
    finally:
        os.chmod(out, 0o755)


def test_hard_and_symbolic_links_are_replaced_not_written_through(tmp_path: Path,
                                                                   capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "run"
    out.mkdir()
    outside_hard = tmp_path / "precious.csv"
    outside_soft = tmp_path / "precious.json"
    outside_hard.write_text("precious data\n", encoding="utf-8")
    outside_soft.write_text("{}\n", encoding="utf-8")
    os.link(outside_hard, out / "trajectory.csv")
    (out / "run.json").symlink_to(outside_soft)
    assert main(["simulate", "--output", str(out), "--json"]) == 0
    assert outside_hard.read_text(encoding="utf-8") == "precious data\n"
    assert outside_soft.read_text(encoding="utf-8") == "{}\n"
    assert os.stat(out / "trajectory.csv").st_nlink == 1 and not (out / "run.json").is_symlink()
    assert verify_manifest(out) is not None
    assert sorted(os.listdir(out)) == sorted([*SIMULATE_FILES, MANIFEST])


def _interrupt_simulate(out: Path) -> tuple[int, bool]:
    """Start ``simulate --output out`` and SIGINT it once its first output file is being written."""
    env = {**os.environ, "PYTHONPATH": str(SRC)}
    proc = subprocess.Popen(
        [sys.executable, "-m", "flexjoint", "simulate", "--controller", "pd-pd", "--disturbance", "uniform",
         "--seed", "7", "--output", str(out)],
        stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, env=env,
    )
    saw_temp = False
    try:
        while proc.poll() is None:
            names = os.listdir(out)
            if any(n.startswith(".~flexjoint-") and n.endswith(SIMULATE_FILES) for n in names):
                saw_temp = True
                proc.send_signal(signal.SIGINT)
                break
            with contextlib.suppress(subprocess.TimeoutExpired):
                proc.wait(timeout=POLL_S)
        _, err = proc.communicate(timeout=HANG_GUARD_S)
    finally:
        if proc.poll() is None:  # pragma: no cover - hang guard
            proc.kill()
    assert "Traceback" not in err.decode(), err
    return proc.returncode, saw_temp


def test_ctrl_c_while_writing_leaves_the_earlier_complete_set(earlier_run: Path) -> None:
    """A real SIGINT to ``python -m flexjoint simulate --output DIR`` over an earlier run."""
    before = _snapshot(earlier_run)
    interrupted = 0
    for _attempt in range(3):
        rc, saw_temp = _interrupt_simulate(earlier_run)
        assert saw_temp, "the output files are written under temporary names first"
        manifest = verify_manifest(earlier_run)  # raises if the manifest does not match the files
        assert manifest is not None, "an interrupted run must leave a complete set"
        assert not any(n.startswith(".~flexjoint-") for n in os.listdir(earlier_run))
        if rc == 130:
            interrupted += 1
            assert _snapshot(earlier_run) == before  # the earlier set, byte for byte
            break
        assert rc == 0  # the signal came after the last rename: the new set is complete
        before = _snapshot(earlier_run)
    assert interrupted, "the SIGINT never landed while the files were being written"


# ------------------------------------------------------------------ tune --export / --gains-out
def _trials(study: Path) -> list[tuple[object, ...]]:
    conn = sqlite3.connect(f"file:{study}?mode=ro", uri=True)
    try:
        return conn.execute("SELECT idx, params, cost, created FROM trials ORDER BY idx").fetchall()
    finally:
        conn.close()


@pytest.mark.skipif(not Path("/proc/version").is_file(), reason="needs /proc")
def test_export_to_an_unwritable_system_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    study = tmp_path / "s.db"
    assert main([*TUNE, "--study", str(study), "--export", "/proc/version"]) == 2
    err = _one_error_line(capsys)
    assert "cannot write --export '/proc/version'" in err
    assert Path("/proc/version").read_text(encoding="utf-8")  # untouched, still readable


@pytest.mark.skipif(not Path("/dev/full").exists(), reason="needs /dev/full")
def test_gains_out_to_a_full_device_after_the_study_ran(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    study = tmp_path / "s.db"
    export = tmp_path / "episodes.csv"
    argv = [*TUNE, "--study", str(study), "--export", str(export)]
    assert main([*argv, "--gains-out", "/dev/full"]) == 2
    err = _one_error_line(capsys)
    assert "cannot write --gains-out '/dev/full': No space left on device" in err
    assert "is saved" in err and "no episode is run again" in err
    assert not export.exists()  # all outputs or none: the CSV is not left looking complete
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.db"]
    trials = _trials(study)
    assert len(trials) == 4
    # the fix the message names: the same command with another path writes both, runs nothing
    assert main([*argv, "--gains-out", str(tmp_path / "best.toml")]) == 0
    assert _trials(study) == trials
    assert export.read_text(encoding="utf-8").count("\n") == 5 and (tmp_path / "best.toml").is_file()


def test_an_output_folder_that_turns_read_only_after_the_work(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                                               capsys: pytest.CaptureFixture[str]) -> None:
    """The up-front check passes, the file system then refuses (e.g. remounted read-only)."""
    real_new_temp = output._new_temp

    def read_only_after_check(directory: Path, name: str) -> Path:
        if name != "probe":
            raise OSError(errno.EROFS, "Read-only file system")
        return real_new_temp(directory, name)

    monkeypatch.setattr(output, "_new_temp", read_only_after_check)
    export = tmp_path / "episodes.csv"
    export.write_text("an earlier export\n", encoding="utf-8")
    assert main([*TUNE, "--study", str(tmp_path / "s.db"), "--export", str(export)]) == 2
    err = _one_error_line(capsys)
    assert "Read-only file system" in err and "mounted read-only" in err
    assert export.read_text(encoding="utf-8") == "an earlier export\n"
    assert len(_trials(tmp_path / "s.db")) == 4


def test_export_into_a_read_only_folder_is_refused_before_the_work(tmp_path: Path,
                                                                   capsys: pytest.CaptureFixture[str]) -> None:
    ro = tmp_path / "ro"
    ro.mkdir()
    os.chmod(ro, 0o555)
    try:
        try:
            (ro / "probe").write_text("x")
        except PermissionError:
            pass
        else:
            pytest.skip("root writes into read-only folders")
        assert main([*TUNE, "--study", str(tmp_path / "s.db"), "--export", str(ro / "e.csv")]) == 2
        assert "no permission" in _one_error_line(capsys)
        assert not (tmp_path / "s.db").exists()
    finally:
        os.chmod(ro, 0o755)


def test_hard_linked_export_is_replaced_not_written_through(tmp_path: Path,
                                                            capsys: pytest.CaptureFixture[str]) -> None:
    other = tmp_path / "other.csv"
    other.write_text("someone else's data\n", encoding="utf-8")
    export = tmp_path / "e.csv"
    os.link(other, export)
    assert main([*TUNE, "--study", str(tmp_path / "s.db"), "--export", str(export)]) == 0
    assert other.read_text(encoding="utf-8") == "someone else's data\n"
    assert export.read_text(encoding="utf-8").startswith("episode,")
