"""Output files that never look complete unless they are (internal, shared by the commands).

Two writers, both all-or-nothing:

* :class:`OutputSet` — a set of files in one directory (``simulate --output DIR``). Every
  file is first written under a hidden temporary name in ``DIR``; only when all of them
  are written does :meth:`OutputSet.commit` remove the old ``manifest.json``, rename each
  temporary file over its final name and write the new manifest, **last**. The manifest
  lists every file of the set with its size and SHA-256, so a folder is complete exactly
  when its manifest is present and matches (:func:`verify_manifest`).
* :class:`OutputFiles` — independent files named by the user (``tune --export CSV
  --gains-out FILE``): each written to a temporary file next to its target, then all
  renamed into place together.

Renaming replaces the *name*: a symbolic link or a hard link at an output name is
replaced by the new file, never written through, so a file elsewhere that shares the
name's inode keeps its bytes. A Ctrl-C (SIGINT) during the writes removes the temporary
files and leaves the earlier output as it was; the renames themselves run with SIGINT
deferred, so an interrupted command leaves either the old set or the new one. A process
killed outright (SIGKILL) can leave hidden temporary files (removed by the next run) and,
if it dies during the renames, a folder without ``manifest.json`` — never a manifest that
does not describe the files beside it.

Every failure raises :class:`~flexjoint.errors.ConfigError` with one line naming the
path, the operating system's reason and the fix.
"""

from __future__ import annotations

import contextlib
import errno
import hashlib
import json
import os
import secrets
import signal
import stat
import threading
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

from .errors import ConfigError

__all__ = ["MANIFEST", "OutputFiles", "OutputSet", "verify_manifest"]

#: Name of the file that marks a complete output set (written last).
MANIFEST = "manifest.json"
#: Version of the manifest layout.
MANIFEST_VERSION = 1
#: Hidden temporary names: ``.~flexjoint-<pid>-<token>-<final name>``.
_TMP_PREFIX = ".~flexjoint-"
_O_NOFOLLOW = getattr(os, "O_NOFOLLOW", 0)


def _reason(exc: BaseException) -> str:
    """The operating system's reason of ``exc`` (``strerror``), else its text."""
    return str(getattr(exc, "strerror", None) or exc)


def _fix_for(exc: BaseException, fallback: str) -> str:
    """What to do about an ``OSError`` (read-only file system, no space, permission)."""
    code = getattr(exc, "errno", None)
    if code == errno.EROFS:
        return f"the file system is mounted read-only; {fallback}"
    if code in (errno.ENOSPC, getattr(errno, "EDQUOT", -1)):
        return f"the disk is full; free some space or {fallback}"
    if code in (errno.EACCES, errno.EPERM):
        return f"no permission to write there; {fallback}"
    return fallback


def _sha256(path: Path) -> tuple[int, str]:
    h = hashlib.sha256()
    size = 0
    with path.open("rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
            size += len(block)
    return size, h.hexdigest()


def _fsync_file(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY | _O_NOFOLLOW)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _fsync_dir(path: Path) -> None:
    with contextlib.suppress(OSError):  # not every platform or file system allows it
        fd = os.open(path, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)


def _new_temp(directory: Path, name: str) -> Path:
    """Create (exclusively, not following links) an empty hidden temporary file for ``name``."""
    while True:
        tmp = directory / f"{_TMP_PREFIX}{os.getpid()}-{secrets.token_hex(4)}-{name}"
        try:
            fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL | _O_NOFOLLOW, 0o666)
        except FileExistsError:  # pragma: no cover - 32 random bits collided
            continue
        os.close(fd)
        return tmp


def _pid_alive(pid: int) -> bool:
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except OSError:  # exists but belongs to someone else
        return True
    return True


def _remove_stale_temps(directory: Path) -> None:
    """Remove temporary files that a killed flexjoint process left in ``directory``."""
    with contextlib.suppress(OSError):
        for entry in os.scandir(directory):
            if not entry.name.startswith(_TMP_PREFIX) or not entry.is_file(follow_symlinks=False):
                continue
            pid_text = entry.name[len(_TMP_PREFIX):].split("-", 1)[0]
            if pid_text.isdigit() and not _pid_alive(int(pid_text)):
                with contextlib.suppress(OSError):
                    os.unlink(entry.path)


@contextlib.contextmanager
def _sigint_deferred() -> Iterator[None]:
    """Hold back Ctrl-C (SIGINT) for the few renames of a commit, then deliver it.

    Only the main thread can change signal handlers; elsewhere this does nothing.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    pending: list[int] = []

    def hold(signum: int, frame: Any) -> None:
        pending.append(signum)

    try:
        previous = signal.signal(signal.SIGINT, hold)
    except (ValueError, OSError):  # pragma: no cover - no signals here
        yield
        return
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)
    if pending:
        raise KeyboardInterrupt


def verify_manifest(directory: str | Path) -> dict[str, Any] | None:
    """Read ``DIR/manifest.json`` and check every file it lists.

    Returns
    -------
    dict or None
        The manifest when it exists and every listed file has the recorded size and
        SHA-256; ``None`` when there is no manifest (the set is incomplete).

    Raises
    ------
    ConfigError
        If the manifest exists but is damaged or does not match the files.
    """
    d = Path(directory)
    path = d / MANIFEST
    if not path.is_file():
        return None
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
        files = data["files"]
    except (OSError, UnicodeDecodeError, ValueError, KeyError, TypeError) as exc:
        raise ConfigError(f"{str(path)!r} is damaged: {exc}") from None
    for name, rec in files.items():
        target = d / name
        if not target.is_file() or target.is_symlink():
            raise ConfigError(f"{str(path)!r} lists {name!r}, which is missing")
        if _sha256(target) != (rec["bytes"], rec["sha256"]):
            raise ConfigError(f"{str(path)!r} does not match {name!r} (size or SHA-256 differ)")
    return dict(data)


class OutputSet:
    """A set of files written into one directory as a unit (see the module docstring).

    Parameters
    ----------
    directory : str or Path
        The output directory (created with its parents). It may itself be a symbolic
        link to a directory: the user named it.
    names : sequence of str
        Plain file names of the set (no ``/``); :data:`MANIFEST` is added.
    fix : str
        The remedy error messages suggest.
    info : mapping, optional
        Extra JSON-safe keys stored in the manifest (e.g. the command).

    Examples
    --------
    >>> import tempfile, pathlib
    >>> d = pathlib.Path(tempfile.mkdtemp()) / "run"
    >>> with OutputSet(d, ["a.txt"]) as out:
    ...     _ = out.path("a.txt").write_text("hello")
    >>> sorted(p.name for p in d.iterdir()), verify_manifest(d)["files"]["a.txt"]["bytes"]
    (['a.txt', 'manifest.json'], 5)
    """

    def __init__(
        self, directory: str | Path, names: Sequence[str], *,
        fix: str = "choose another --output directory", info: Mapping[str, Any] | None = None,
    ) -> None:
        self.directory = Path(directory)
        self.names = tuple(names)
        for n in self.names:
            if not n or "/" in n or os.sep in n or n in (".", "..") or n == MANIFEST or n.startswith(_TMP_PREFIX):
                raise ConfigError(f"invalid output file name {n!r}")
        if len(set(self.names)) != len(self.names):
            raise ConfigError("output file names must be distinct")
        self.fix = fix
        self.info = dict(info or {})
        self._temps: dict[str, Path] = {}
        self._open = False
        self._done = False

    # ----------------------------------------------------------------- phases
    def _fail(self, what: str, exc: BaseException) -> ConfigError:
        return ConfigError(f"cannot write {what}: {_reason(exc)}; {_fix_for(exc, self.fix)}")

    def prepare(self) -> OutputSet:
        """Create the directory and check that the set can be written there; return ``self``.

        Nothing in the directory is changed: an entry at one of the names that is a
        directory (not a link to one) is refused, since a file cannot replace it.
        """
        out = self.directory
        shown = repr(str(out))
        try:
            if out.exists() and not out.is_dir():
                raise ConfigError(f"output path {shown} exists and is not a directory; {self.fix}")
            out.mkdir(parents=True, exist_ok=True)
        except (OSError, ValueError) as exc:
            raise ConfigError(
                f"cannot write to output directory {shown}: {_reason(exc)}; {_fix_for(exc, self.fix)}"
            ) from None
        try:
            probe = _new_temp(out, "probe")
            os.unlink(probe)
        except OSError as exc:
            raise ConfigError(
                f"cannot write to output directory {shown}: {_reason(exc)}; {_fix_for(exc, self.fix)}"
            ) from None
        for name in (*self.names, MANIFEST):
            target = out / name
            if target.is_dir() and not target.is_symlink():
                raise ConfigError(
                    f"{str(target)!r} is a directory, so the output file {name!r} cannot be written there; "
                    f"remove it or {self.fix}"
                )
        _remove_stale_temps(out)
        self._open = True
        return self

    def path(self, name: str) -> Path:
        """The temporary path to write file ``name`` of the set to (created empty).

        Write it completely (any writer that takes a path); :meth:`commit` moves it
        into place. The suffix is the final name's, so format-from-suffix writers work.
        """
        if not self._open:
            self.prepare()
        if name not in self.names:
            raise ConfigError(f"{name!r} is not a file of this output set ({', '.join(self.names)})")
        if name in self._temps:
            return self._temps[name]
        with _sigint_deferred():  # a temporary file is always registered for abort()
            try:
                tmp = _new_temp(self.directory, name)
            except OSError as exc:
                raise self._fail(repr(str(self.directory / name)), exc) from None
            self._temps[name] = tmp
        return tmp

    def commit(self) -> list[Path]:
        """Move every file into place and write the manifest last; return the final paths."""
        if self._done:
            return [self.directory / n for n in (*self.names, MANIFEST)]
        missing = [n for n in self.names if n not in self._temps]
        if missing:
            self.abort()
            raise ConfigError(f"output set incomplete: {', '.join(missing)} not written")
        out = self.directory
        files: dict[str, dict[str, Any]] = {}
        try:
            for name in self.names:
                tmp = self._temps[name]
                _fsync_file(tmp)
                size, digest = _sha256(tmp)
                files[name] = {"bytes": size, "sha256": digest}
            with _sigint_deferred():  # registered for abort() as soon as it exists
                manifest_tmp = _new_temp(out, MANIFEST)
                self._temps[MANIFEST] = manifest_tmp
            from . import __version__

            body = {"manifest_version": MANIFEST_VERSION, "flexjoint_version": __version__,
                    **self.info, "complete": True, "files": files}
            manifest_tmp.write_text(json.dumps(body, indent=2, sort_keys=False) + "\n", encoding="utf-8")
            _fsync_file(manifest_tmp)
        except OSError as exc:
            self.abort()
            raise self._fail(f"the output set in {str(out)!r}", exc) from None
        except BaseException:  # Ctrl-C before the renames: the earlier output stays as it was
            self.abort()
            raise
        with _sigint_deferred():
            step = "removing the old manifest"
            try:
                old = out / MANIFEST
                if os.path.lexists(old):
                    os.unlink(old)  # from here on the folder does not look complete
                for name in (*self.names, MANIFEST):
                    step = f"{str(out / name)!r}"
                    os.replace(self._temps[name], out / name)  # replaces links, never follows them
                    del self._temps[name]
                _fsync_dir(out)
            except OSError as exc:
                self.abort()
                raise ConfigError(
                    f"cannot write {step}: {_reason(exc)}; the output in {str(out)!r} is incomplete "
                    f"(no {MANIFEST}); {_fix_for(exc, self.fix)}"
                ) from None
        self._done = True
        return [out / n for n in (*self.names, MANIFEST)]

    def abort(self) -> None:
        """Remove the temporary files written so far (the earlier output stays as it was)."""
        for tmp in self._temps.values():
            with contextlib.suppress(OSError):
                os.unlink(tmp)
        self._temps.clear()

    def __enter__(self) -> OutputSet:
        return self.prepare() if not self._open else self

    def __exit__(self, exc_type: Any, exc: Any, tb: Any) -> None:
        if exc_type is not None:
            self.abort()
            if isinstance(exc, OSError):
                raise self._fail(f"the output set in {str(self.directory)!r}", exc) from None
            return
        self.commit()


class OutputFiles:
    """Independent output files named by the user, written all-or-nothing.

    Each :meth:`path` call names one target (with the option that named it, for
    messages) and returns where to write it: a temporary file next to the target, or
    the target itself when it is an existing special file (``/dev/stdout``, a FIFO),
    which cannot be replaced. :meth:`commit` (on leaving the ``with`` block) renames the
    temporary files into place; any failure removes them and leaves every target as it
    was. A target given as a symbolic link is followed (the user named it): the file
    behind the link is replaced. A regular file keeps its permission bits.

    Parameters
    ----------
    note : str
        Appended to every error message (e.g. what was already saved, how to rerun).
    """

    def __init__(self, note: str = "") -> None:
        self.note = note
        self._items: list[tuple[str, Path, Path, Path | None]] = []  # (label, shown, final, temp)

    def _fail(self, label: str, shown: Path, exc: BaseException) -> ConfigError:
        note = f"; {self.note}" if self.note else ""
        fix = _fix_for(exc, f"give another {label} path")
        return ConfigError(f"cannot write {label} {str(shown)!r}: {_reason(exc)}; {fix}{note}")

    @staticmethod
    def check(target: str | Path, label: str) -> None:
        """Check, before any work, that ``target`` can be written (raise ConfigError if not).

        A missing directory, a directory at the target and a directory where no file
        can be created are refused; existing special files are accepted as they are.
        """
        shown = Path(target)
        real = Path(os.path.realpath(shown))
        try:
            if real.is_dir():
                raise ConfigError(f"{label} {str(shown)!r} is a directory; give a file path")
            if real.exists() and not stat.S_ISREG(real.stat().st_mode):
                return
            if not real.parent.is_dir():
                raise ConfigError(f"{label} {str(shown)!r}: directory {str(shown.parent)!r} does not exist")
            probe = _new_temp(real.parent, "probe")
            os.unlink(probe)
        except OSError as exc:
            fix = _fix_for(exc, f"give another {label} path")
            raise ConfigError(f"cannot write {label} {str(shown)!r}: {_reason(exc)}; {fix}") from None

    def path(self, target: str | Path, label: str) -> Path:
        """Where to write ``target`` (named by option ``label``) now."""
        shown = Path(target)
        real = Path(os.path.realpath(shown))
        try:
            if real.is_dir():
                raise ConfigError(f"{label} {str(shown)!r} is a directory; give a file path")
            st = real.stat() if real.exists() else None
            if st is not None and not stat.S_ISREG(st.st_mode):
                self._items.append((label, shown, real, None))
                return real  # a device or a pipe: written in place
            tmp = _new_temp(real.parent, real.name)
            if st is not None:
                os.chmod(tmp, stat.S_IMODE(st.st_mode))
        except OSError as exc:
            self.abort()
            raise self._fail(label, shown, exc) from None
        self._items.append((label, shown, real, tmp))
        return tmp

    def commit(self) -> None:
        """Rename every temporary file into place."""
        with _sigint_deferred():
            for label, shown, real, tmp in self._items:
                if tmp is None:
                    continue
                try:
                    _fsync_file(tmp)
                    os.replace(tmp, real)
                except OSError as exc:
                    self.abort()
                    raise self._fail(label, shown, exc) from None
                _fsync_dir(real.parent)
        self._items.clear()

    def abort(self) -> None:
        """Remove the temporary files (targets stay as they were)."""
        for _label, _shown, _real, tmp in self._items:
            if tmp is not None:
                with contextlib.suppress(OSError):
                    os.unlink(tmp)
        self._items.clear()

    def fail_on(self, exc: OSError) -> ConfigError:
        """The one-line error for ``exc`` raised while writing the most recent target."""
        if self._items:
            label, shown, _real, _tmp = self._items[-1]
        else:  # pragma: no cover - nothing named yet
            label, shown = "output", Path("?")
        return self._fail(label, shown, exc)

    def __enter__(self) -> OutputFiles:
        return self

    def __exit__(self, exc_type: Any, exc: Any, tb: Any) -> None:
        if exc_type is not None:
            error = self.fail_on(exc) if isinstance(exc, OSError) else None
            self.abort()
            if error is not None:
                raise error from None
            return
        self.commit()
