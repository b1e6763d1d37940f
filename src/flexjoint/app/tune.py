"""The bench's ``Tune`` button: ``flexjoint tune`` in a child process, watched through its study file.

A :class:`TuneJob` runs ``python -m flexjoint tune … --json --no-progress`` (the same
command a user would type, shown on the page) in its own process, so the tuner never holds
up the web server, and the study is the ordinary resumable SQLite study of
``flexjoint tune``. A monitor thread reads the study file (``load_study``: readers need no
lock) a few times a second for the progress bar and the best-so-far curve. **Cancel**
sends the process SIGINT: ``flexjoint tune`` saves every finished episode and exits with
status 130, so rerunning the command (or pressing ``Tune`` again with the same study
name) resumes it.
"""

from __future__ import annotations

import json
import math
import shlex
import signal
import subprocess
import sys
import threading
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..disturbances import Disturbance
from ..errors import ConfigError, FlexjointError
from ..references import Reference

__all__ = ["MAX_TUNE_BUDGET", "TuneJob", "TuneProgress", "TuneRequest"]

#: Largest budget the page may ask for (episodes).
MAX_TUNE_BUDGET = 5000
#: Seconds between two reads of the study file while the tuner runs.
POLL_S = 0.25
#: Seconds a cancelled or stopped tuner gets to save and exit before it is killed.
STOP_GRACE_S = 20.0


def _num(v: float) -> str:
    return "inf" if v == math.inf else repr(float(v))


def _set(event: threading.Event) -> threading.Event:
    event.set()
    return event


@dataclass(frozen=True)
class TuneRequest:
    """What the ``Tune`` button runs (validated numbers and names only).

    Attributes
    ----------
    controller : str
    study : Path
        Study file (inside the app's folder).
    budget : int
        Episodes in total.
    seed : int
        Study seed.
    reference : Reference
    disturbance : Disturbance
    plant : str
        ``"paper"`` or the plant file given to ``flexjoint app --plant``.
    tuner : str
        Tuner name (the default tuner unless given).
    """

    controller: str
    study: Path
    budget: int
    seed: int
    reference: Reference
    disturbance: Disturbance
    plant: str = "paper"
    tuner: str = ""

    def __post_init__(self) -> None:
        from ..tuning import DEFAULT_TUNER

        if not self.tuner:
            object.__setattr__(self, "tuner", DEFAULT_TUNER)
        if isinstance(self.budget, bool) or not isinstance(self.budget, int) or not 1 <= self.budget <= MAX_TUNE_BUDGET:
            raise ConfigError(f"budget must be a whole number of episodes in [1, {MAX_TUNE_BUDGET}]")
        self.argv()  # refuses settings flexjoint tune cannot express

    def argv(self) -> list[str]:
        """Arguments of ``flexjoint tune`` for this request.

        Raises
        ------
        ConfigError
            For a reference or disturbance parameter that ``flexjoint tune`` has no option
            for (a square wave's low value, a disturbance's onset, width or frequency):
            the tune would not be of what the bench shows.
        """
        ref, dist = self.reference, self.disturbance
        out = ["tune", "--controller", self.controller, "--study", str(self.study), "--budget", str(self.budget),
               "--seed", str(self.seed), "--tuner", self.tuner, "--plant", self.plant,
               "--reference", ref.kind, "--ref-amplitude", _num(ref.amplitude)]
        defaults = Reference()
        if ref.kind == "step":
            out += ["--ref-switch-time", _num(ref.switch_time)]
        elif ref.kind == "sine":
            out += ["--ref-frequency", _num(ref.omega), "--ref-phase", _num(ref.phase)]
        elif ref.kind == "square":
            if ref.low != defaults.low:
                raise ConfigError("flexjoint tune has no option for the square wave's low value; "
                                  "set it to 0 to tune")
            out += ["--ref-period", _num(ref.period)]
        else:
            raise ConfigError(f"the bench does not tune on a {ref.kind} reference")
        out += ["--disturbance", dist.kind]
        if dist.kind != "none":
            plain = Disturbance(dist.kind)
            for name, label in (("t0", "onset"), ("width", "width"), ("frequency", "frequency")):
                if getattr(dist, name) != getattr(plain, name):
                    raise ConfigError(f"flexjoint tune has no option for the disturbance's {label}; "
                                      f"set it to {getattr(plain, name):g} to tune")
            if dist.amplitude2 is not None and dist.amplitude2 != dist.amplitude:
                raise ConfigError("flexjoint tune takes one disturbance amplitude for link and motor")
            out += ["--amplitude", _num(dist.amplitude), "--redraw", dist.redraw]
        return [*out, "--json", "--no-progress"]

    def command_line(self) -> str:
        """The equivalent command, as a user would type it."""
        return shlex.join(["flexjoint", *self.argv()])


@dataclass(frozen=True)
class TuneProgress:
    """A snapshot of a tune job.

    Attributes
    ----------
    state : {"idle", "running", "done", "cancelled", "failed"}
    episodes, budget : int
        Episodes stored in the study so far, and the study's budget.
    best_so_far : tuple of float
        Running minimum of the cost per episode (``inf`` until one does not diverge).
    best_params : dict of str to float or None
        Best parameters so far (free and fixed, by name).
    best_cost : float
        Best cost so far, rad (``inf`` if none).
    message : str
        What happened (the error of a failed run, how to resume a cancelled one).
    study : str
        Study file.
    command : str
        The command line that runs.
    controller : str
    """

    state: str = "idle"
    episodes: int = 0
    budget: int = 0
    best_so_far: tuple[float, ...] = ()
    best_params: dict[str, float] | None = None
    best_cost: float = math.inf
    message: str = ""
    study: str = ""
    command: str = ""
    controller: str = ""

    @property
    def active(self) -> bool:
        """Whether the tuner is running."""
        return self.state == "running"


@dataclass(eq=False)
class TuneJob:
    """One tuner at a time for one app: start, watch, cancel, stop.

    Parameters
    ----------
    python : str
        Interpreter that runs ``-m flexjoint tune`` (this one by default).
    env : mapping, optional
        Environment of the child (this process's by default); the folder holding this
        flexjoint is put first on its ``PYTHONPATH``.
    """

    python: str = sys.executable
    env: Mapping[str, str] | None = None
    _lock: threading.Lock = field(default_factory=threading.Lock, repr=False)
    _proc: subprocess.Popen[str] | None = field(default=None, repr=False)
    _progress: TuneProgress = field(default_factory=TuneProgress, repr=False)
    _finished: threading.Event = field(default_factory=lambda: _set(threading.Event()), repr=False)
    _cancelled: bool = field(default=False, repr=False)

    def _child_env(self) -> dict[str, str]:
        """The child's environment: this flexjoint first on its path, so both run the same code."""
        import os

        env = dict(os.environ if self.env is None else self.env)
        here = str(Path(__file__).resolve().parents[2])
        env["PYTHONPATH"] = os.pathsep.join([here, *[p for p in env.get("PYTHONPATH", "").split(os.pathsep) if p]])
        return env

    def progress(self) -> TuneProgress:
        """The latest snapshot."""
        with self._lock:
            return self._progress

    def start(self, request: TuneRequest) -> TuneProgress:
        """Start ``flexjoint tune`` for ``request``.

        Raises
        ------
        ConfigError
            If a tuner is already running.
        """
        with self._lock:
            if self._proc is not None and self._proc.poll() is None:
                raise ConfigError("a tuner is already running; cancel it first")
            cmd = [self.python, "-m", "flexjoint", *request.argv()]
            try:
                proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                        stdin=subprocess.DEVNULL, env=self._child_env())
            except OSError as exc:
                raise ConfigError(f"cannot start the tuner: {exc.strerror or exc}") from None
            self._proc = proc
            self._cancelled = False
            self._finished = finished = threading.Event()
            resumed = request.study.exists()
            self._progress = TuneProgress(
                "running", 0, request.budget, (), None, math.inf,
                f"resuming the study in {request.study.name}" if resumed else "starting the tuner…",
                str(request.study), request.command_line(), request.controller)
        output: dict[str, str] = {}
        done = threading.Event()
        reader = threading.Thread(target=self._communicate, args=(proc, output, done), daemon=True,
                                  name="flexjoint-tune-output")
        watcher = threading.Thread(target=self._watch, args=(proc, request, output, done, finished), daemon=True,
                                   name="flexjoint-tune-watch")
        reader.start()
        watcher.start()
        return self.progress()

    @staticmethod
    def _communicate(proc: subprocess.Popen[str], output: dict[str, str], done: threading.Event) -> None:
        out, err = proc.communicate()
        output["stdout"], output["stderr"] = out or "", err or ""
        done.set()

    def _read_study(self, request: TuneRequest) -> None:
        from ..tuning import load_study

        try:
            res = load_study(request.study, stability=False)
        except (FlexjointError, OSError, ValueError, KeyError):
            return  # not created yet, or caught between two writes: the next read sees it
        best = res.best_params
        with self._lock:
            p = self._progress
            self._progress = TuneProgress(
                p.state, res.episodes, res.budget, tuple(float(v) for v in res.best_so_far),
                None if best is None else {k: float(v) for k, v in best.items()}, float(res.best_cost),
                p.message if res.episodes == 0 else f"{res.episodes} of {res.budget} episodes",
                p.study, p.command, p.controller)

    def _watch(self, proc: subprocess.Popen[str], request: TuneRequest, output: dict[str, str],
               done: threading.Event, finished: threading.Event) -> None:
        try:
            self._follow(proc, request, output, done)
        finally:
            finished.set()

    def _follow(self, proc: subprocess.Popen[str], request: TuneRequest, output: dict[str, str],
                done: threading.Event) -> None:
        while not done.wait(POLL_S):
            self._read_study(request)
        self._read_study(request)
        rc = proc.returncode
        err_lines = [ln for ln in output.get("stderr", "").splitlines() if ln.strip()]
        with self._lock:
            p = self._progress
            if rc == 0:
                state, message = "done", f"finished: {p.episodes} episodes"
                try:
                    data = json.loads(output.get("stdout", ""))
                    if data.get("best_cost") is None:
                        message += "; every episode diverged, so there are no best gains"
                except ValueError:
                    pass
            elif rc == 130 or self._cancelled:
                state = "cancelled"
                message = (f"cancelled after {p.episodes} episodes; every finished episode is saved: press Tune "
                           "with the same study name (or run the command) to resume")
            else:
                state = "failed"
                errors = [ln for ln in err_lines if ln.startswith("flexjoint: error:")]
                message = (errors[-1] if errors else (err_lines[-1] if err_lines else f"exit status {rc}"))
                message = message.removeprefix("flexjoint: error: ")
            self._progress = TuneProgress(state, p.episodes, p.budget, p.best_so_far, p.best_params, p.best_cost,
                                          message, p.study, p.command, p.controller)

    def cancel(self) -> TuneProgress:
        """Ask the running tuner to stop (SIGINT: it saves and exits); nothing if none runs."""
        with self._lock:
            proc = self._proc
            if proc is None or proc.poll() is not None:
                return self._progress
            self._cancelled = True
            proc.send_signal(signal.SIGINT)
            p = self._progress
            self._progress = TuneProgress(p.state, p.episodes, p.budget, p.best_so_far, p.best_params, p.best_cost,
                                          "cancelling: the tuner saves its episodes…", p.study, p.command,
                                          p.controller)
        return self.progress()

    def wait(self, timeout: float | None = None) -> bool:
        """Wait until the job's process has ended and its outcome is known; return whether it has."""
        return self._finished.wait(timeout)

    def stop(self, timeout: float = STOP_GRACE_S) -> None:
        """Cancel a running tuner and wait for it (killed if it does not end within ``timeout`` s)."""
        self.cancel()
        with self._lock:
            proc = self._proc
        if proc is None:
            return
        try:
            proc.wait(timeout)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
        self._finished.wait(5.0)

    def describe(self) -> dict[str, Any]:
        """The snapshot as JSON-safe data (for tests and logs)."""
        p = self.progress()
        return {"state": p.state, "episodes": p.episodes, "budget": p.budget,
                "best_cost": p.best_cost if math.isfinite(p.best_cost) else None, "message": p.message,
                "study": p.study, "command": p.command}
