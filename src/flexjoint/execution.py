"""One execution layer for batch work: episodes in chunks, in this process or on Dask.

Batch work is a set of ``B`` episodes whose inputs — controller and gains, plant, initial
state, disturbance seed, one entry per episode — are all fixed before the work is split.
The layer cuts the episodes into chunks (contiguous index ranges), runs each chunk as one
call of :func:`flexjoint.simulate_batch` on its slice of every per-episode input (the
shared inputs — reference, disturbance, :class:`~flexjoint.SimConfig` — passed unchanged),
and puts the results back in episode order. Because an episode's result depends only on
its own inputs, the results are bit-identical whatever runs them and however they are cut.

Targets (the ``scheduler`` argument, ``--scheduler`` on the command line):

``None`` or ``"in-process"`` (default)
    This process: each chunk is one ``simulate_batch`` call spread over Numba's threads
    (``numba.set_num_threads``), as flexjoint has always run.
``"local:N"``
    A :class:`distributed.LocalCluster` of ``N`` single-threaded worker processes on this
    machine (loopback only), started for the run and shut down after it.
``"tcp://HOST:PORT"`` (or another Dask address)
    A running Dask scheduler (``dask scheduler``) and its workers (``dask worker``),
    for example on several machines; see ``docs/distributed.md``.
a :class:`distributed.Client`
    An existing client (a dask-jobqueue cluster, a notebook session); it is used, not closed.

Chunk size, unless given: two probe chunks of real episodes (1 and
:data:`PROBE_EPISODES`) measure the per-task overhead ``t_o`` (round trip of the
one-episode chunk minus one episode) and the cost of one episode ``t_ep``; then
:func:`choose_chunk_size` takes the largest of the sizes that keep the overhead below
:data:`OVERHEAD_FRACTION` of a task, limited so that every task slot gets about
:data:`CHUNKS_PER_SLOT` chunks (load balance at the end of the run, a fine progress bar)
and no chunk holds more than :data:`MAX_TASK_S` of work (what a lost worker costs).

Numba on workers: a worker plugin checks on connect that the worker runs the same
flexjoint (version and source), NumPy and Numba as the client (:func:`environment_signature`)
and compiles the kernel once — or loads it from Numba's on-disk cache — under an exclusive
per-machine file lock, so that worker processes never write the cache at the same time
(numba/numba#4807). Every task checks the signature again (a worker that joins later
cannot run another version silently).

Faults: the chunks of a worker that dies are rerun elsewhere by Dask; every episode is
returned exactly once. Interrupting (Ctrl-C) cancels the tasks and shuts down a cluster
that the layer started.

Examples
--------
>>> import numpy as np
>>> from flexjoint import paper_preset
>>> from flexjoint.execution import run_episodes
>>> gains = np.tile(paper_preset("pd-pd").to_array(), (5, 1))
>>> gains[:, 0] = np.linspace(40.0, 60.0, 5)
>>> res = run_episodes({"gains": gains}, {"controller": "pd-pd"}, chunk_size=2)
>>> res["cost"].shape, res.n_chunks
((5,), 3)
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import inspect
import math
import os
import platform
import tempfile
import time
import uuid
from collections import deque
from collections.abc import Callable, Generator, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol, TypeVar, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from .errors import ConfigError, ExecutionError, FlexjointError

if TYPE_CHECKING:  # pragma: no cover
    from .simulate import BatchResult

__all__ = [
    "CHUNKS_PER_SLOT",
    "DEFAULT_OUTPUTS",
    "IN_PROCESS",
    "MAX_TASK_S",
    "OUTPUTS",
    "OVERHEAD_FRACTION",
    "PROBE_EPISODES",
    "SCHEDULER_HELP",
    "ArraySource",
    "Chunk",
    "ChunkSizing",
    "ChunkStream",
    "EpisodeOutput",
    "EpisodeResults",
    "EpisodeSource",
    "Executor",
    "Target",
    "choose_chunk_size",
    "environment_signature",
    "parse_scheduler",
    "run_episodes",
    "run_tasks",
    "warm_up",
]

T = TypeVar("T")

#: Name of the default target: this process.
IN_PROCESS = "in-process"
#: One-line description of the accepted targets (for ``--help`` texts).
SCHEDULER_HELP = (
    "where the episodes run: in-process (default: this process, Numba's threads), "
    "local:N (N worker processes on this machine, started for the run) or the address "
    "of a running Dask scheduler, tcp://HOST:PORT"
)
#: Largest share of a task's time the per-task overhead may take (automatic chunk size).
OVERHEAD_FRACTION = 0.02
#: Chunks per task slot the automatic size aims at (load balance, progress granularity).
CHUNKS_PER_SLOT = 16
#: Most work in one chunk, s (bounds what a lost worker costs and the memory of a task).
MAX_TASK_S = 30.0
#: Episodes of the second probe chunk that measures the cost of one episode.
PROBE_EPISODES = 256
#: Episodes per ``simulate_batch`` call when an output needs recorded trajectories.
RECORD_BATCH = 256
#: Tasks kept in flight per task slot (the next one is queued while one runs).
WINDOW_PER_SLOT = 2
#: Seconds to wait for a scheduler to answer, and for a first worker to join.
CONNECT_TIMEOUT_S = 5.0
WORKER_TIMEOUT_S = 60.0
#: Largest ``local:N``.
MAX_LOCAL_WORKERS = 1024
_ADDRESS_SCHEMES = ("tcp", "tls", "ws", "wss", "ucx")


# ------------------------------------------------------------------ targets
@dataclass(frozen=True)
class Target:
    """Where batch work runs (see :func:`parse_scheduler`).

    Attributes
    ----------
    kind : {"in-process", "local", "address", "client"}
    workers : int
        Worker processes of a ``local`` cluster (0 otherwise).
    address : str
        Scheduler address of an ``address`` target (``""`` otherwise).
    client : distributed.Client or None
        The client of a ``client`` target.
    """

    kind: str
    workers: int = 0
    address: str = ""
    client: Any = field(default=None, compare=False, repr=False)

    def __str__(self) -> str:
        if self.kind == "local":
            return f"local:{self.workers}"
        if self.kind == "address":
            return self.address
        if self.kind == "client":
            try:
                return str(self.client.scheduler.address)
            except AttributeError:
                return "a Dask client"
        return IN_PROCESS


def parse_scheduler(scheduler: str | Target | Any = None) -> Target:
    """Parse a target: ``None``/``"in-process"``, ``"local"``/``"local:N"``, an address or a Client.

    Parameters
    ----------
    scheduler : str, Target, distributed.Client or None
        ``"local"`` alone means one worker per CPU; an address is
        ``SCHEME://HOST:PORT`` with scheme ``tcp``, ``tls``, ``ws``, ``wss`` or ``ucx``
        (``HOST:PORT`` alone means ``tcp://HOST:PORT``).

    Raises
    ------
    ConfigError
        For anything else.

    Examples
    --------
    >>> str(parse_scheduler("local:2")), parse_scheduler(None).kind
    ('local:2', 'in-process')
    >>> parse_scheduler("10.0.0.5:8786").address
    'tcp://10.0.0.5:8786'
    """
    if isinstance(scheduler, Target):
        return scheduler
    if scheduler is None:
        return Target(IN_PROCESS)
    if not isinstance(scheduler, str):
        if type(scheduler).__name__ == "Client" and type(scheduler).__module__.startswith("distributed"):
            return Target("client", client=scheduler)
        raise ConfigError(
            f"scheduler must be a string or a distributed.Client, got {type(scheduler).__name__}"
        )
    text = scheduler.strip()
    fix = (f"scheduler {scheduler!r} is not understood; give {IN_PROCESS}, local:N (N worker "
           "processes on this machine) or the address of a Dask scheduler, tcp://HOST:PORT")
    if text in (IN_PROCESS, "inprocess", "none"):
        return Target(IN_PROCESS)
    if text == "local":
        return Target("local", workers=max(1, os.cpu_count() or 1))
    if text.startswith("local:"):
        count = text[len("local:"):]
        if not count.isdigit() or not 1 <= int(count) <= MAX_LOCAL_WORKERS:
            raise ConfigError(f"local:N needs a whole number of workers 1 … {MAX_LOCAL_WORKERS}, got {scheduler!r}")
        return Target("local", workers=int(count))
    scheme, sep, rest = text.partition("://")
    if not sep:
        scheme, rest = "tcp", text
    if scheme not in _ADDRESS_SCHEMES:
        raise ConfigError(fix)
    host, colon, port = rest.rpartition(":")
    if not colon or not host or not port.isdigit() or not 1 <= int(port) <= 65535 or "/" in rest:
        raise ConfigError(fix)
    return Target("address", address=f"{scheme}://{host}:{int(port)}")


# ------------------------------------------------------------------ outputs
def _peak_torque(res: BatchResult) -> NDArray[np.float64]:
    """``max_n |u_n|`` over the control steps run (the metric of :class:`flexjoint.metrics.Metrics`)."""
    direct = getattr(res, "peak_torque", None)
    if direct is not None:
        return np.asarray(direct, dtype=np.float64)
    from .simulate import CONTROL_SIGNALS

    if res.signals is None:  # pragma: no cover - run_chunk records when this is needed
        raise ExecutionError("peak_torque needs recorded trajectories")
    u = np.abs(res.signals[:, :, CONTROL_SIGNALS.index("u")])
    ran = np.arange(u.shape[1])[None, :] < res.n_control_done[:, None]
    return np.max(np.where(ran, u, 0.0), axis=1)


def _reported(values: NDArray[np.float64] | None, name: str) -> NDArray[np.float64]:
    if values is None:  # pragma: no cover - simulate_batch always fills them
        raise ExecutionError(f"the kernel did not report {name}")
    return values


def _kernel_reports(name: str) -> bool:
    from .simulate import BatchResult

    return name in {f.name for f in dataclasses.fields(BatchResult)}


@dataclass(frozen=True)
class EpisodeOutput:
    """A per-episode output the layer can return (an entry of :data:`OUTPUTS`).

    Attributes
    ----------
    name : str
    description : str
        What it is, with its unit.
    extract : callable
        ``BatchResult -> ndarray`` with the episode axis first.
    needs_record : callable
        ``() -> bool``: whether ``extract`` needs ``record=True`` (asked on the worker).
    """

    name: str
    description: str
    extract: Callable[[BatchResult], NDArray[Any]]
    needs_record: Callable[[], bool] = lambda: False


#: Outputs by name. Adding one is one entry; every target computes them the same way.
OUTPUTS: dict[str, EpisodeOutput] = {o.name: o for o in (
    EpisodeOutput("cost", "cost J, rad (+inf if the episode diverged)", lambda r: r.cost),
    EpisodeOutput("diverged", "whether the episode diverged", lambda r: r.diverged),
    EpisodeOutput("peak_torque", "max |u| over the control steps run, N·m", _peak_torque,
                  lambda: not _kernel_reports("peak_torque")),
    EpisodeOutput("effort", "∫ u² dt of the applied torque, N²·m²·s", lambda r: _reported(r.effort, "effort")),
    EpisodeOutput("energy", "∫ |u x4| dt: the motor's absolute mechanical work, J",
                  lambda r: _reported(r.energy, "energy")),
    EpisodeOutput("final_state", "last valid state x1 … x4, (B, 4)", lambda r: r.final_state),
    EpisodeOutput("n_control_done", "control steps started before the episode ended",
                  lambda r: r.n_control_done),
)}
#: Outputs returned unless others are asked for.
DEFAULT_OUTPUTS: tuple[str, ...] = ("cost", "diverged")


def _check_outputs(outputs: Sequence[str]) -> tuple[str, ...]:
    if isinstance(outputs, str):
        outputs = (outputs,)
    names = tuple(outputs)
    unknown = [n for n in names if n not in OUTPUTS]
    if unknown or not names or len(set(names)) != len(names):
        raise ConfigError(
            f"outputs must be distinct names from {', '.join(OUTPUTS)}, got {list(names)}"
        )
    return names


# ------------------------------------------------------------------ inputs
@lru_cache(maxsize=1)
def batch_arguments() -> frozenset[str]:
    """Keyword arguments of :func:`flexjoint.simulate_batch` the layer may pass (not ``record``, ``parallel``)."""
    from .simulate import simulate_batch

    return frozenset(inspect.signature(simulate_batch).parameters) - {"record", "parallel"}


@runtime_checkable
class EpisodeSource(Protocol):
    """Per-episode inputs of ``len(source)`` episodes, handed out by index range.

    ``slice(start, stop)`` returns the :func:`flexjoint.simulate_batch` keyword arguments
    of episodes ``start … stop - 1``, each with ``stop - start`` entries along its first
    axis. It is called in the client, and must give the same values for an episode
    whatever the range it is asked in (so the split cannot change a result).
    """

    def __len__(self) -> int:
        """Number of episodes."""
        ...

    def slice(self, start: int, stop: int) -> Mapping[str, Any]:
        """Per-episode inputs of episodes ``start … stop - 1``."""
        ...


def _take(value: Any, start: int, stop: int) -> Any:
    if isinstance(value, np.ndarray):
        return value[start:stop]
    return list(value[start:stop])


class ArraySource:
    """An :class:`EpisodeSource` over arrays and sequences held in memory.

    Parameters
    ----------
    inputs : mapping
        ``simulate_batch`` keyword → array or sequence with one entry per episode along
        its first axis (``gains`` (B, 14), ``plant`` (B, 7) or B PlantParams, ``x0`` (B, 4),
        ``seeds`` (B,), a sequence of B ControllerSpec as ``controller``, …). Every value
        is sliced the same way, so inputs added to ``simulate_batch`` later need nothing here.

    Raises
    ------
    ConfigError
        If a key is not a ``simulate_batch`` argument, a value is not a sequence, or the
        lengths differ.
    """

    def __init__(self, inputs: Mapping[str, Any]) -> None:
        if not isinstance(inputs, Mapping) or not inputs:
            raise ConfigError("per-episode inputs must be a non-empty mapping of simulate_batch arguments")
        allowed = batch_arguments()
        lengths: dict[str, int] = {}
        held: dict[str, Any] = {}
        for key, value in inputs.items():
            if key not in allowed:
                raise ConfigError(
                    f"per-episode input {key!r} is not a simulate_batch argument; "
                    f"choose from {', '.join(sorted(allowed))}"
                )
            if isinstance(value, (str, bytes, Mapping)) or not hasattr(value, "__len__") or (
                    isinstance(value, np.ndarray) and value.ndim == 0):
                raise ConfigError(
                    f"per-episode input {key!r} must be an array or a sequence with one entry per "
                    "episode; pass values common to every episode as shared inputs"
                )
            held[key] = value if isinstance(value, np.ndarray) else list(value)
            lengths[key] = len(value)
        if len(set(lengths.values())) != 1:
            raise ConfigError(f"per-episode inputs have different lengths: {lengths}")
        self._inputs = held
        self._n = next(iter(lengths.values()))

    def __len__(self) -> int:
        return self._n

    def slice(self, start: int, stop: int) -> dict[str, Any]:
        """Inputs of episodes ``start … stop - 1``."""
        return {k: _take(v, start, stop) for k, v in self._inputs.items()}


def _as_source(episodes: EpisodeSource | Mapping[str, Any]) -> EpisodeSource:
    if isinstance(episodes, Mapping):
        return ArraySource(episodes)
    if isinstance(episodes, EpisodeSource):
        return episodes
    raise ConfigError(
        f"episodes must be a mapping of per-episode inputs or an EpisodeSource, got {type(episodes).__name__}"
    )


def _check_shared(shared: Mapping[str, Any] | None, source: EpisodeSource) -> dict[str, Any]:
    out = dict(shared or {})
    allowed = batch_arguments()
    for key in out:
        if key not in allowed:
            raise ConfigError(
                f"shared input {key!r} is not a simulate_batch argument; choose from {', '.join(sorted(allowed))}"
            )
    both = sorted(set(out) & set(source.slice(0, min(1, len(source)))))
    if both:
        raise ConfigError(f"input(s) {', '.join(both)} given both per episode and shared; give each once")
    return out


# ------------------------------------------------------------------ environment
@lru_cache(maxsize=1)
def _source_digest() -> str:
    root = Path(__file__).resolve().parent
    digest = hashlib.sha256()
    for path in sorted([*root.rglob("*.py"), *root.rglob("*.toml")]):
        digest.update(path.relative_to(root).as_posix().encode())
        digest.update(b"\0")
        digest.update(path.read_bytes())
    return digest.hexdigest()[:16]


@lru_cache(maxsize=1)
def environment_signature() -> tuple[tuple[str, str], ...]:
    """What must be equal on the client and every worker for results to be identical.

    Returns
    -------
    tuple of (name, value)
        flexjoint's version and a digest of its source files, NumPy, Numba and the
        Python version (major.minor).
    """
    import numba

    from . import __version__

    return (
        ("flexjoint", __version__),
        ("flexjoint source", _source_digest()),
        ("numpy", np.__version__),
        ("numba", numba.__version__),
        ("python", ".".join(platform.python_version_tuple()[:2])),
    )


def check_environment(expected: Sequence[tuple[str, str]], where: str = "a Dask worker") -> None:
    """Raise :class:`ConfigError` if this process's :func:`environment_signature` differs.

    ``expected`` is the client's signature; ``where`` names this process in the message.
    """
    mine = dict(environment_signature())
    theirs = dict(expected)
    if mine == theirs:
        return
    version = theirs.get("flexjoint", "?")
    differ = [k for k in theirs if mine.get(k) != theirs[k]]
    if differ == ["flexjoint source"]:
        what = (f"a different build of flexjoint {mine['flexjoint']} than the client "
                "(its source files differ: another checkout or local changes)")
    else:
        what = ", ".join(f"{k} {mine.get(k, '?')}" for k in differ if k != "flexjoint source") + \
            " where the client has " + ", ".join(f"{k} {theirs[k]}" for k in differ if k != "flexjoint source")
    raise ConfigError(
        f"{where} runs {what}; install the same flexjoint ({version}), NumPy and Numba on every "
        "worker as on the client, so that every machine computes the same numbers"
    )


@contextlib.contextmanager
def _machine_lock() -> Iterator[None]:
    """Exclusive lock beside Numba's cache of flexjoint (per machine); a no-op where it cannot be taken."""
    try:
        from numba.core.caching import FunctionCache

        from .simulate import simulate_batch

        folder = Path(FunctionCache(simulate_batch).cache_path)
        folder.mkdir(parents=True, exist_ok=True)
    except Exception:
        folder = Path(tempfile.gettempdir())
    path = folder / "flexjoint-warm-up.lock"
    try:
        import fcntl
    except ImportError:  # pragma: no cover - non-POSIX
        yield
        return
    try:
        fd = os.open(path, os.O_RDWR | os.O_CREAT | getattr(os, "O_NOFOLLOW", 0), 0o666)
    except OSError:
        yield
        return
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        yield
    finally:
        os.close(fd)


def warm_up() -> float:
    """Compile the serial kernel in this process, or load it from Numba's cache; return seconds.

    Runs under an exclusive per-machine lock, so that several processes starting at once
    never write Numba's on-disk cache together: the first compiles and writes, the others
    then load what it wrote.
    """
    from .controllers import GAIN_FIELDS
    from .simulate import SimConfig, simulate_batch

    t0 = time.perf_counter()
    with _machine_lock():
        simulate_batch("pd-pd", np.zeros(len(GAIN_FIELDS)), config=SimConfig(duration=0.05), parallel=False)
    return time.perf_counter() - t0


def prepare_worker(signature: Sequence[tuple[str, str]], where: str) -> float:
    """What a worker does when it connects: check the environment, then :func:`warm_up`."""
    check_environment(signature, where=f"Dask worker {where}")
    return warm_up()


# ------------------------------------------------------------------ chunks
@dataclass(frozen=True)
class ChunkTask:
    """One chunk as sent to where it runs (internal but picklable)."""

    start: int
    stop: int
    inputs: Mapping[str, Any]
    shared: Mapping[str, Any]
    outputs: tuple[str, ...]
    transform: Callable[[dict[str, Any]], Mapping[str, Any]] | None
    parallel: bool
    signature: tuple[tuple[str, str], ...]


@dataclass(frozen=True)
class Chunk:
    """The outputs of episodes ``start … stop - 1``.

    Attributes
    ----------
    start, stop : int
    outputs : dict of ndarray
        One array per requested output, episode axis first.
    compute_s : float
        Time spent where the chunk ran (transform and simulation), s.
    """

    start: int
    stop: int
    outputs: dict[str, NDArray[Any]]
    compute_s: float

    def __len__(self) -> int:
        return self.stop - self.start


def run_chunk(task: ChunkTask) -> Chunk:
    """Run one chunk: ``transform`` the inputs, then ``simulate_batch`` (where the chunk runs)."""
    from .simulate import simulate_batch

    check_environment(task.signature)
    t0 = time.perf_counter()
    inputs = dict(task.inputs)
    if task.transform is not None:
        inputs = dict(task.transform(inputs))
    n = task.stop - task.start
    record = any(OUTPUTS[name].needs_record() for name in task.outputs)
    step = RECORD_BATCH if record else max(n, 1)
    parts: list[dict[str, NDArray[Any]]] = []
    for a in range(0, n, step):
        b = min(n, a + step)
        sub = inputs if (a, b) == (0, n) else {k: _take(v, a, b) for k, v in inputs.items()}
        res = simulate_batch(**task.shared, **sub, record=record, parallel=task.parallel)
        if len(res) != b - a:
            raise ExecutionError(
                f"a chunk of {b - a} episodes gave {len(res)} results: a per-episode input has the wrong length"
            )
        parts.append({name: np.asarray(OUTPUTS[name].extract(res)) for name in task.outputs})
    outputs = {name: (parts[0][name] if len(parts) == 1 else np.concatenate([p[name] for p in parts]))
               for name in task.outputs}
    return Chunk(task.start, task.stop, outputs, time.perf_counter() - t0)


@dataclass(frozen=True)
class ChunkSizing:
    """How the chunk size of a run was chosen.

    Attributes
    ----------
    chunk_size : int
        Episodes per chunk.
    slots : int
        Task slots (worker threads) when it was chosen.
    task_overhead_s, episode_cost_s : float or None
        Measured per-task overhead and cost of one episode, s (``None`` when the size was given).
    rule : str
        ``"given"``, ``"overhead"`` (the size that keeps the overhead small), ``"balance"``
        (chunks per slot), ``"cap"`` (most work per chunk), ``"slots"`` (one chunk per slot)
        or ``"all"`` (one chunk).
    """

    chunk_size: int
    slots: int
    task_overhead_s: float | None
    episode_cost_s: float | None
    rule: str

    def to_dict(self) -> dict[str, Any]:
        """The fields as a dictionary."""
        return dataclasses.asdict(self)


def choose_chunk_size(
    n_episodes: int,
    slots: int,
    task_overhead_s: float,
    episode_cost_s: float,
    *,
    overhead_fraction: float = OVERHEAD_FRACTION,
    chunks_per_slot: int = CHUNKS_PER_SLOT,
    max_task_s: float = MAX_TASK_S,
) -> ChunkSizing:
    """Episodes per chunk from the measured per-task overhead and episode cost.

    With ``N`` episodes, ``W`` slots, overhead ``t_o`` and episode cost ``t_ep``::

        c_overhead = ceil(t_o / (overhead_fraction · t_ep))   # overhead ≤ 2 % of a task
        c_balance  = ceil(N / (chunks_per_slot · W))          # ≈ 16 chunks per slot
        c_cap      = floor(max_task_s / t_ep)                 # ≤ 30 s of work per chunk
        c_slots    = ceil(N / W)                              # never fewer chunks than slots
        chunk      = min(c_slots, max(c_overhead, min(c_balance, c_cap)))

    The overhead bound wins over balance, but not over keeping every slot busy: with fewer
    episodes than ``W · c_overhead`` one chunk per slot (``t_o + c_slots · t_ep``) is faster
    than leaving slots idle.

    Examples
    --------
    >>> s = choose_chunk_size(10**6, 2, task_overhead_s=4e-3, episode_cost_s=3e-5)
    >>> s.chunk_size, s.rule
    (31250, 'balance')
    >>> choose_chunk_size(10**5, 200, task_overhead_s=4e-3, episode_cost_s=3e-5).chunk_size
    500
    """
    n = max(int(n_episodes), 1)
    w = max(int(slots), 1)
    t_ep = max(float(episode_cost_s), 1e-9)
    t_o = max(float(task_overhead_s), 0.0)
    c_over = max(1, math.ceil(t_o / (overhead_fraction * t_ep)))
    c_bal = max(1, math.ceil(n / (chunks_per_slot * w)))
    c_cap = max(1, math.floor(max_task_s / t_ep))
    c_slots = max(1, math.ceil(n / w))
    size, rule = (c_bal, "balance") if c_bal <= c_cap else (c_cap, "cap")
    if c_over > size:
        size, rule = c_over, "overhead"
    if size >= c_slots:
        size, rule = c_slots, ("all" if w == 1 or c_slots == n else "slots")
    return ChunkSizing(size, w, t_o, t_ep, rule)


def _split(ranges: Sequence[tuple[int, int]], size: int) -> deque[tuple[int, int]]:
    out: deque[tuple[int, int]] = deque()
    for a, b in ranges:
        out.extend((s, min(b, s + size)) for s in range(a, b, size))
    return out


def _check_ranges(ranges: Sequence[tuple[int, int]] | None, n: int) -> list[tuple[int, int]]:
    if ranges is None:
        return [(0, n)] if n else []
    out: list[tuple[int, int]] = []
    for r in ranges:
        a, b = (int(v) for v in r)
        if not 0 <= a < b <= n:
            raise ConfigError(f"episode range {r!r} is not inside 0 … {n}")
        out.append((a, b))
    ordered = sorted(out)
    if any(ordered[i][1] > ordered[i + 1][0] for i in range(len(ordered) - 1)):
        raise ConfigError("episode ranges overlap; every episode must be run once")
    return out


def _check_chunk_size(chunk_size: int | None) -> int | None:
    if chunk_size is None:
        return None
    if isinstance(chunk_size, bool) or not isinstance(chunk_size, (int, np.integer)) or chunk_size < 1:
        raise ConfigError(f"chunk size must be a positive whole number of episodes, got {chunk_size!r}")
    return int(chunk_size)


class ChunkStream:
    """Chunks of a run, in the order they finish (from :meth:`Executor.stream`).

    Iterate to get each :class:`Chunk` once. :attr:`sizing` is set once the chunk size is
    known (after the probe chunks). :meth:`close` (or leaving a ``with`` block) cancels
    the chunks not yet finished.
    """

    def __init__(self, executor: Executor, source: EpisodeSource, shared: dict[str, Any],
                 outputs: tuple[str, ...], chunk_size: int | None, ranges: list[tuple[int, int]],
                 transform: Callable[[dict[str, Any]], Mapping[str, Any]] | None) -> None:
        self._ex = executor
        self._source = source
        self._shared = shared
        self._outputs = outputs
        self._size = chunk_size
        self._ranges = ranges
        self._transform = transform
        self.sizing: ChunkSizing | None = None
        self.n_chunks = 0
        self._gen: Generator[Chunk, None, None] = self._run()

    def __iter__(self) -> ChunkStream:
        return self

    def __enter__(self) -> ChunkStream:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __next__(self) -> Chunk:
        return next(self._gen)

    def close(self) -> None:
        """Stop: cancel what is not finished."""
        self._gen.close()

    def _task(self, a: int, b: int) -> ChunkTask:
        inputs = self._source.slice(a, b)
        # On Dask each worker thread runs one chunk at a time on one core (the cluster is the
        # parallelism); only in-process chunks spread over Numba's threads.
        parallel = self._ex.parallel and self._ex.target.kind == IN_PROCESS
        return ChunkTask(a, b, inputs, self._shared, self._outputs, self._transform,
                         parallel, environment_signature())

    def _run(self) -> Generator[Chunk, None, None]:
        todo = deque(self._ranges)
        total = sum(b - a for a, b in todo)
        if self._size is not None:
            self.sizing = ChunkSizing(self._size, self._ex.slots, None, None, "given")
        else:
            # Probe with real episodes (their results are kept): 1 episode, then up to
            # PROBE_EPISODES, each alone on the cluster, timed from here.
            probes: list[tuple[float, Chunk]] = []
            for want in (1, PROBE_EPISODES):
                if not todo:
                    break
                a, b = todo.popleft()
                stop = min(b, a + want)
                if stop < b:
                    todo.appendleft((stop, b))
                t0 = time.perf_counter()
                chunk = self._ex._run_now(self._task(a, stop))
                probes.append((time.perf_counter() - t0, chunk))
                self.n_chunks += 1
                yield chunk
            (t1, c1) = probes[0] if probes else (0.0, None)
            c2 = probes[-1][1] if probes else None
            t_ep = (c2.compute_s / len(c2)) if c2 is not None and len(c2) else 1e-4
            t_o = max(t1 - t_ep, 1e-6) if c1 is not None else 0.0
            remaining = sum(b - a for a, b in todo)
            self.sizing = choose_chunk_size(max(remaining, 1), self._ex.slots, t_o, t_ep)
            if remaining == 0:
                self.sizing = dataclasses.replace(self.sizing, chunk_size=max(total, 1), rule="all")
        pieces = _split(list(todo), self.sizing.chunk_size)
        for chunk in self._ex._run_many(pieces, self._task):
            self.n_chunks += 1
            yield chunk


@dataclass(frozen=True)
class EpisodeResults:
    """Outputs of :func:`run_episodes`, in episode order.

    Attributes
    ----------
    outputs : dict of ndarray
        One read-only array per output name, episode axis first.
    n_episodes : int
    scheduler : str
        Where the episodes ran.
    sizing : ChunkSizing
        How the chunk size was chosen.
    n_chunks : int
    wall_time_s : float
        From the first chunk sent to the last result, s (cluster start-up excluded).
    """

    outputs: dict[str, NDArray[Any]]
    n_episodes: int
    scheduler: str
    sizing: ChunkSizing
    n_chunks: int
    wall_time_s: float

    def __getitem__(self, name: str) -> NDArray[Any]:
        try:
            return self.outputs[name]
        except KeyError:
            raise KeyError(f"no output {name!r}; this run has {', '.join(self.outputs)}") from None

    def __len__(self) -> int:
        return self.n_episodes


# ------------------------------------------------------------------ executor
class Executor:
    """A target opened for a series of runs (cluster started and workers warmed once).

    Parameters
    ----------
    scheduler : str, Target, distributed.Client or None
        See :func:`parse_scheduler`.
    parallel : bool
        In-process target only: spread each chunk over Numba's threads.
    connect_timeout : float
        Seconds to wait for a scheduler address to answer.
    worker_timeout : float
        Seconds to wait for a first worker to join a scheduler that has none.

    Raises
    ------
    ConfigError
        If the scheduler cannot be reached (the message names the address and the fix),
        distributed is not installed, or a worker runs another flexjoint.

    Examples
    --------
    >>> import numpy as np
    >>> from flexjoint.execution import Executor
    >>> with Executor() as ex:
    ...     res = ex.run_episodes({"seeds": np.arange(3)}, {"controller": "pd-pd",
    ...                           "gains": np.ones(14), "disturbance": "uniform"})
    >>> res["cost"].shape
    (3,)
    """

    def __init__(self, scheduler: str | Target | Any = None, *, parallel: bool = True,
                 connect_timeout: float = CONNECT_TIMEOUT_S, worker_timeout: float = WORKER_TIMEOUT_S) -> None:
        self.target = parse_scheduler(scheduler)
        self.parallel = bool(parallel)
        self.connect_timeout = float(connect_timeout)
        self.worker_timeout = float(worker_timeout)
        self._backend: Any = None
        self._started = False

    # -- life cycle
    def __enter__(self) -> Executor:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.close()

    def start(self) -> Executor:
        """Start the cluster or connect (idempotent); in-process does nothing."""
        if self._started:
            return self
        if self.target.kind != IN_PROCESS:
            try:
                from . import _dask
            except ImportError as exc:
                raise ConfigError(
                    f"running on Dask needs the distributed package ({exc}); "
                    "install it with: pip install 'flexjoint[distributed]'"
                ) from None
            self._backend = _dask.Backend(self.target, self.connect_timeout, self.worker_timeout)
            try:
                self._backend.start(environment_signature())
            except BaseException:
                self._backend.close()
                self._backend = None
                raise
        self._started = True
        return self

    def close(self) -> None:
        """Shut down a cluster this executor started, or disconnect (idempotent)."""
        if self._backend is not None:
            backend, self._backend = self._backend, None
            backend.close()
        self._started = False

    @property
    def slots(self) -> int:
        """Task slots: worker threads of the cluster, or 1 in-process."""
        if self._backend is None:
            return 1
        return int(self._backend.slots())

    def __str__(self) -> str:
        return str(self.target)

    # -- running chunks
    def _run_now(self, task: ChunkTask) -> Chunk:
        self.start()
        if self._backend is None:
            return run_chunk(task)
        (chunk,) = self._backend.run_chunks(deque([(task.start, task.stop)]), lambda a, b: task, 1)
        return chunk

    def _run_many(self, pieces: deque[tuple[int, int]], make: Callable[[int, int], ChunkTask]) -> Iterator[Chunk]:
        self.start()
        if self._backend is None:
            while pieces:
                a, b = pieces.popleft()
                yield run_chunk(make(a, b))
            return
        yield from self._backend.run_chunks(pieces, make, WINDOW_PER_SLOT * max(self.slots, 1))

    def stream(
        self,
        episodes: EpisodeSource | Mapping[str, Any],
        shared: Mapping[str, Any] | None = None,
        *,
        outputs: Sequence[str] = DEFAULT_OUTPUTS,
        chunk_size: int | None = None,
        ranges: Sequence[tuple[int, int]] | None = None,
        transform: Callable[[dict[str, Any]], Mapping[str, Any]] | None = None,
    ) -> ChunkStream:
        """Chunks of episodes as they finish (for journals and progress); see :meth:`run_episodes`.

        Parameters
        ----------
        ranges : sequence of (start, stop), optional
            Run only these episode ranges (non-overlapping); default all episodes.
        """
        source = _as_source(episodes)
        return ChunkStream(self, source, _check_shared(shared, source), _check_outputs(outputs),
                           _check_chunk_size(chunk_size), _check_ranges(ranges, len(source)), transform)

    def run_episodes(
        self,
        episodes: EpisodeSource | Mapping[str, Any],
        shared: Mapping[str, Any] | None = None,
        *,
        outputs: Sequence[str] = DEFAULT_OUTPUTS,
        chunk_size: int | None = None,
        transform: Callable[[dict[str, Any]], Mapping[str, Any]] | None = None,
        progress: bool = False,
        desc: str | None = None,
    ) -> EpisodeResults:
        """Run every episode and return the outputs in episode order.

        Parameters
        ----------
        episodes : mapping or EpisodeSource
            Per-episode :func:`flexjoint.simulate_batch` arguments, one entry per episode
            along the first axis (see :class:`ArraySource`).
        shared : mapping, optional
            Arguments common to every episode (``controller`` name, ``reference``,
            ``disturbance``, ``config``, …), passed unchanged to every chunk.
        outputs : sequence of str
            Names from :data:`OUTPUTS` (default ``cost``, ``diverged``).
        chunk_size : int, optional
            Episodes per chunk; default chosen by :func:`choose_chunk_size`.
        transform : callable, optional
            ``dict -> mapping`` applied to each chunk's per-episode inputs where the chunk
            runs (a picklable, module-level function). It must be a pure function of each
            episode's own inputs, so the split cannot change a result.
        progress : bool
            Show a tqdm progress bar (episodes).
        desc : str, optional
            Progress-bar label.

        Returns
        -------
        EpisodeResults
        """
        stream = self.stream(episodes, shared, outputs=outputs, chunk_size=chunk_size, transform=transform)
        n = len(stream._source)
        arrays: dict[str, NDArray[Any]] = {}
        seen = np.zeros(n, dtype=np.int64)
        from tqdm.auto import tqdm

        t0 = time.perf_counter()
        with tqdm(total=n, unit="episode", desc=desc, disable=not progress, leave=False) as bar:
            try:
                for chunk in stream:
                    for name, values in chunk.outputs.items():
                        if name not in arrays:
                            arrays[name] = np.empty((n, *values.shape[1:]), dtype=values.dtype)
                        arrays[name][chunk.start:chunk.stop] = values
                    seen[chunk.start:chunk.stop] += 1
                    bar.update(len(chunk))
            finally:
                stream.close()
        if n and not np.all(seen == 1):
            raise ExecutionError(f"{int(np.sum(seen != 1))} episodes were not returned exactly once")
        for values in arrays.values():
            values.setflags(write=False)
        if not arrays:
            arrays = {name: np.empty(0) for name in stream._outputs}
        sizing = stream.sizing or ChunkSizing(0, self.slots, None, None, "all")
        return EpisodeResults(arrays, n, str(self), sizing, stream.n_chunks, time.perf_counter() - t0)

    # -- running other tasks
    def iter_tasks(self, calls: Sequence[Callable[[], T]]) -> Iterator[tuple[int, T]]:
        """Run ``calls`` (picklable zero-argument callables, e.g. ``functools.partial``).

        Yields ``(index, result)`` as each finishes. In-process they run one after the
        other here; on Dask each is one task (rerun elsewhere if its worker dies), so a
        call must be safe to run again: one that writes a file must be given its own path
        and resume from what is there (like a tuning study).
        """
        self.start()
        if self._backend is None:
            for i, call in enumerate(calls):
                yield i, call()
            return
        yield from self._backend.run_calls(list(calls), environment_signature())

    def run_tasks(self, calls: Sequence[Callable[[], T]]) -> list[T]:
        """:meth:`iter_tasks`, results in the order of ``calls``."""
        out: dict[int, T] = {}
        for i, result in self.iter_tasks(calls):
            out[i] = result
        return [out[i] for i in range(len(out))]


def run_call(call: Callable[[], T], signature: tuple[tuple[str, str], ...]) -> T:
    """Run one task of :meth:`Executor.iter_tasks` where it was sent (checks the environment first)."""
    check_environment(signature)
    return call()


def run_episodes(
    episodes: EpisodeSource | Mapping[str, Any],
    shared: Mapping[str, Any] | None = None,
    *,
    scheduler: str | Target | Executor | Any = None,
    outputs: Sequence[str] = DEFAULT_OUTPUTS,
    chunk_size: int | None = None,
    transform: Callable[[dict[str, Any]], Mapping[str, Any]] | None = None,
    progress: bool = False,
    desc: str | None = None,
    parallel: bool = True,
) -> EpisodeResults:
    """Run a batch of episodes on a target and return the outputs in episode order.

    The documented entry point for batch work: see :meth:`Executor.run_episodes` for the
    arguments. ``scheduler`` is a target (:func:`parse_scheduler`) started and stopped
    for this call, or an open :class:`Executor` (reused, left open).

    Examples
    --------
    >>> import numpy as np
    >>> from flexjoint import paper_preset, simulate_batch
    >>> seeds = np.arange(4)
    >>> shared = {"controller": paper_preset("fuzzy-fuzzy"), "disturbance": "uniform"}
    >>> res = run_episodes({"seeds": seeds}, shared, outputs=("cost", "peak_torque"), chunk_size=3)
    >>> bool(np.array_equal(res["cost"], simulate_batch(seeds=seeds, **shared).cost))
    True
    """
    if isinstance(scheduler, Executor):
        return scheduler.run_episodes(episodes, shared, outputs=outputs, chunk_size=chunk_size,
                                      transform=transform, progress=progress, desc=desc)
    with Executor(scheduler, parallel=parallel) as ex:
        return ex.run_episodes(episodes, shared, outputs=outputs, chunk_size=chunk_size,
                               transform=transform, progress=progress, desc=desc)


def run_tasks(calls: Sequence[Callable[[], T]], *, scheduler: str | Target | Executor | Any = None) -> list[T]:
    """Run zero-argument callables on a target, results in order (see :meth:`Executor.iter_tasks`)."""
    if isinstance(scheduler, Executor):
        return scheduler.run_tasks(calls)
    with Executor(scheduler) as ex:
        return ex.run_tasks(calls)


def wrap_task_error(exc: BaseException, what: str) -> FlexjointError:
    """A flexjoint error for a failed remote task (flexjoint's own errors pass unchanged)."""
    if isinstance(exc, FlexjointError):
        return exc
    name = type(exc).__name__
    if name == "KilledWorker":
        return ExecutionError(
            f"{what} was running on Dask workers that died each time (out of memory, or killed); "
            "give the workers more memory or use a smaller --chunk-size"
        )
    if name in ("CancelledError", "FutureCancelledError"):
        return ExecutionError(f"{what} was cancelled: the connection to the Dask scheduler was lost")
    return ExecutionError(f"{what} failed on a worker: {name}: {exc}")


def new_run_id() -> str:
    """A short random identifier for task keys (so two runs on one scheduler never share keys)."""
    return uuid.uuid4().hex[:12]
