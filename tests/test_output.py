"""flexjoint._output: output sets and files written all-or-nothing, replaced instead of written through."""

from __future__ import annotations

import errno
import json
import os
import signal
import stat
from pathlib import Path

import pytest

import flexjoint._output as output
from flexjoint._output import MANIFEST, OutputFiles, OutputSet, verify_manifest
from flexjoint.errors import ConfigError


def _write_set(directory: Path, contents: dict[str, str]) -> None:
    with OutputSet(directory, list(contents)) as out:
        for name, text in contents.items():
            out.path(name).write_text(text, encoding="utf-8")


def _entries(directory: Path) -> list[str]:
    return sorted(os.listdir(directory))


def test_a_set_is_committed_with_its_manifest_last(tmp_path: Path) -> None:
    out = tmp_path / "run"
    _write_set(out, {"a.csv": "1,2\n", "b.json": "{}\n"})
    assert _entries(out) == ["a.csv", "b.json", MANIFEST]
    manifest = verify_manifest(out)
    assert manifest is not None and manifest["complete"] is True
    assert manifest["files"]["a.csv"]["bytes"] == 4
    # the recorded digest is the file's own SHA-256 (checked independently)
    import hashlib

    assert manifest["files"]["b.json"]["sha256"] == hashlib.sha256(b"{}\n").hexdigest()


def test_an_exception_while_writing_leaves_the_old_set_untouched(tmp_path: Path) -> None:
    out = tmp_path / "run"
    _write_set(out, {"a.csv": "old a\n", "b.json": "old b\n"})
    before = {n: (out / n).read_bytes() for n in _entries(out)}
    for exc in (RuntimeError("boom"), KeyboardInterrupt()):
        with pytest.raises(type(exc)), OutputSet(out, ["a.csv", "b.json"]) as s:
            s.path("a.csv").write_text("new a\n", encoding="utf-8")
            raise exc
        assert {n: (out / n).read_bytes() for n in _entries(out)} == before  # no temporary file left
    assert verify_manifest(out) is not None


def test_an_incomplete_set_is_refused_and_changes_nothing(tmp_path: Path) -> None:
    out = tmp_path / "run"
    _write_set(out, {"a.csv": "old\n", "b.json": "old\n"})
    before = {n: (out / n).read_bytes() for n in _entries(out)}
    with pytest.raises(ConfigError, match=r"b\.json not written"), OutputSet(out, ["a.csv", "b.json"]) as s:
        s.path("a.csv").write_text("new\n", encoding="utf-8")
    assert {n: (out / n).read_bytes() for n in _entries(out)} == before


def test_links_at_output_names_are_replaced_never_written_through(tmp_path: Path) -> None:
    out = tmp_path / "run"
    out.mkdir()
    hard_target = tmp_path / "elsewhere-hard.csv"
    soft_target = tmp_path / "elsewhere-soft.json"
    hard_target.write_text("keep hard\n", encoding="utf-8")
    soft_target.write_text("keep soft\n", encoding="utf-8")
    os.link(hard_target, out / "a.csv")
    (out / "b.json").symlink_to(soft_target)
    _write_set(out, {"a.csv": "new a\n", "b.json": "new b\n"})
    assert hard_target.read_text(encoding="utf-8") == "keep hard\n"
    assert soft_target.read_text(encoding="utf-8") == "keep soft\n"
    assert (out / "a.csv").read_text(encoding="utf-8") == "new a\n" and os.stat(out / "a.csv").st_nlink == 1
    assert not (out / "b.json").is_symlink() and (out / "b.json").read_text(encoding="utf-8") == "new b\n"


def test_a_directory_at_an_output_name_is_refused_before_anything_is_written(tmp_path: Path) -> None:
    out = tmp_path / "run"
    (out / "b.json").mkdir(parents=True)
    with pytest.raises(ConfigError, match="is a directory"):
        OutputSet(out, ["a.csv", "b.json"]).prepare()
    assert _entries(out) == ["b.json"]


def test_an_os_error_during_the_writes_is_one_config_error(tmp_path: Path) -> None:
    out = tmp_path / "run"
    _write_set(out, {"a.csv": "old\n"})
    before = {n: (out / n).read_bytes() for n in _entries(out)}
    with pytest.raises(ConfigError) as info, OutputSet(out, ["a.csv"]) as s:
        s.path("a.csv")
        raise OSError(errno.ENOSPC, "No space left on device")
    msg = str(info.value)
    assert "No space left on device" in msg and "disk is full" in msg and "\n" not in msg
    assert {n: (out / n).read_bytes() for n in _entries(out)} == before


def test_a_failed_rename_leaves_no_manifest(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    out = tmp_path / "run"
    _write_set(out, {"a.csv": "old a\n", "b.csv": "old b\n"})
    real_replace = os.replace
    calls = []

    def flaky(src: str | Path, dst: str | Path) -> None:
        calls.append(dst)
        if len(calls) == 2:
            raise OSError(errno.EIO, "Input/output error")
        real_replace(src, dst)

    monkeypatch.setattr(output.os, "replace", flaky)
    with pytest.raises(ConfigError, match="incomplete"):
        _write_set(out, {"a.csv": "new a\n", "b.csv": "new b\n"})
    # a mix of new and old files, but no manifest: the folder does not look complete
    assert verify_manifest(out) is None
    assert not any(n.startswith(".~flexjoint-") for n in _entries(out))


def test_ctrl_c_during_the_renames_is_deferred_until_the_set_is_complete(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    out = tmp_path / "run"
    _write_set(out, {"a.csv": "old a\n", "b.csv": "old b\n"})
    real_replace = os.replace
    sent = []
    # whatever handler was installed before (the default, or one a library put there) comes back
    before = signal.getsignal(signal.SIGINT)

    def replace_then_interrupt(src: str | Path, dst: str | Path) -> None:
        real_replace(src, dst)
        if not sent:
            sent.append(dst)
            os.kill(os.getpid(), signal.SIGINT)  # a real Ctrl-C, between two renames

    monkeypatch.setattr(output.os, "replace", replace_then_interrupt)
    with pytest.raises(KeyboardInterrupt):
        _write_set(out, {"a.csv": "new a\n", "b.csv": "new b\n"})
    manifest = verify_manifest(out)
    assert manifest is not None and sorted(manifest["files"]) == ["a.csv", "b.csv"]
    assert (out / "b.csv").read_text(encoding="utf-8") == "new b\n"
    assert signal.getsignal(signal.SIGINT) is before


def test_stale_temporary_files_of_dead_processes_are_removed(tmp_path: Path) -> None:
    out = tmp_path / "run"
    out.mkdir()
    dead = out / ".~flexjoint-999999999-abcd-a.csv"  # no such pid
    mine = out / f".~flexjoint-{os.getpid()}-abcd-a.csv"
    dead.write_text("x", encoding="utf-8")
    mine.write_text("x", encoding="utf-8")
    _write_set(out, {"a.csv": "a\n"})
    assert not dead.exists() and mine.exists()


def test_a_damaged_or_mismatching_manifest_is_reported(tmp_path: Path) -> None:
    out = tmp_path / "run"
    _write_set(out, {"a.csv": "a\n"})
    (out / "a.csv").write_text("edited\n", encoding="utf-8")
    with pytest.raises(ConfigError, match="does not match"):
        verify_manifest(out)
    (out / MANIFEST).write_text("{", encoding="utf-8")
    with pytest.raises(ConfigError, match="damaged"):
        verify_manifest(out)


def test_output_files_are_renamed_together_or_not_at_all(tmp_path: Path) -> None:
    a, b = tmp_path / "a.csv", tmp_path / "b.toml"
    a.write_text("old a\n", encoding="utf-8")
    os.chmod(a, 0o600)
    with OutputFiles() as files:
        files.path(a, "--export").write_text("new a\n", encoding="utf-8")
        files.path(b, "--gains-out").write_text("new b\n", encoding="utf-8")
    assert a.read_text(encoding="utf-8") == "new a\n" and b.read_text(encoding="utf-8") == "new b\n"
    assert stat.S_IMODE(a.stat().st_mode) == 0o600  # the replaced file keeps its permissions
    with pytest.raises(ConfigError) as info, OutputFiles(note="the study is saved") as files:
        files.path(a, "--export").write_text("newer a\n", encoding="utf-8")
        files.path(b, "--gains-out")
        raise OSError(errno.EIO, "Input/output error")
    assert "--gains-out" in str(info.value) and "the study is saved" in str(info.value)
    assert a.read_text(encoding="utf-8") == "new a\n" and b.read_text(encoding="utf-8") == "new b\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.csv", "b.toml"]


def test_output_files_write_special_files_in_place(tmp_path: Path) -> None:
    with OutputFiles() as files:
        path = files.path("/dev/null", "--export")
        assert path == Path("/dev/null")
        path.write_text("discarded\n", encoding="utf-8")
    assert Path("/dev/null").is_char_device()


@pytest.mark.skipif(not Path("/dev/full").exists(), reason="needs /dev/full")
def test_a_full_device_is_one_config_error() -> None:
    with pytest.raises(ConfigError) as info, OutputFiles() as files:
        files.path("/dev/full", "--gains-out").write_text("x" * 100, encoding="utf-8")
    assert "No space left on device" in str(info.value)


def test_output_files_check_refuses_before_the_work(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="does not exist"):
        OutputFiles.check(tmp_path / "missing" / "x.csv", "--export")
    with pytest.raises(ConfigError, match="is a directory"):
        OutputFiles.check(tmp_path, "--export")
    OutputFiles.check(tmp_path / "fine.csv", "--export")
    OutputFiles.check("/dev/null", "--export")
    assert list(tmp_path.iterdir()) == []


def test_manifest_is_strict_json_with_the_version(tmp_path: Path) -> None:
    from flexjoint import __version__

    out = tmp_path / "run"
    with OutputSet(out, ["a.txt"], info={"command": "test"}) as s:
        s.path("a.txt").write_text("a", encoding="utf-8")
    data = json.loads((out / MANIFEST).read_text(encoding="utf-8"))
    assert data["flexjoint_version"] == __version__ and data["command"] == "test"
    assert list(data)[-1] == "files"
