"""The batch runner: seeded items, resumable Parquet store, Dask execution.

A batch is a :class:`BatchPlan`: one item function and a tuple of :class:`BatchItem` (JSON
parameters plus a seed spawned from one master seed with :class:`numpy.random.SeedSequence`),
sharing a JSON ``context``. :func:`run_batch` runs the items on a Dask cluster (a local one
by default, or an existing one by scheduler address) or serially in this process, and
writes

``OUT/manifest.json``
    The plan: kind, function, master seed, context hash and every item's index, key and
    parameters (rewritten at the end with the counts).
``OUT/parts/<key>.parquet``
    One row per item, written atomically (temporary file + rename) as soon as the item
    completes, on success (``status = "ok"``) or failure (``status = "error"`` with the
    exception's type and message).
``OUT/results.parquet``
    The consolidated table of the plan's items in index order (rewritten at the end of
    every run, also an interrupted one).

The item key is a hash of the function's name, the item's parameters and seed and the
context, so a rerun recognises finished items whatever their order or position, and only
the missing (and by default the failed) items run again. An item's result depends only on
its parameters, context and seed, never on the worker or the order of completion, so a
parallel run reproduces the serial one item by item.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import math
import os
import platform
import sys
import tempfile
import time
import traceback
import warnings
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType
from typing import Any

import numpy as np

from ornithopter.errors import ModelError

__all__ = [
    "FORMAT_VERSION",
    "BatchItem",
    "BatchPlan",
    "BatchResult",
    "item_seed",
    "make_plan",
    "read_results",
    "run_batch",
]

#: Version of the on-disk layout (part in every item key: a new layout reruns everything).
FORMAT_VERSION = 1

#: Environment set in every local worker before it starts (one thread each for BLAS,
#: OpenMP and numba, so that n workers use n cores).
THREAD_ENV: Mapping[str, str] = MappingProxyType({
    "OMP_NUM_THREADS": "1",
    "OPENBLAS_NUM_THREADS": "1",
    "MKL_NUM_THREADS": "1",
    "NUMEXPR_NUM_THREADS": "1",
    "VECLIB_MAXIMUM_THREADS": "1",
    "NUMBA_NUM_THREADS": "1",
})

_RESERVED = ("index", "key", "status", "error_type", "error_message", "warnings", "wall_time")


# ---------------------------------------------------------------------- JSON canonical form
def _jsonable(value: Any, where: str) -> Any:
    """A JSON-able copy of ``value`` (numpy scalars and arrays become Python ones)."""
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        v = float(value)
        if not math.isfinite(v):
            raise ModelError(f"{where}: parameters must be finite, got {v}")
        return v
    if value is None or isinstance(value, str):
        return value
    if isinstance(value, np.ndarray):
        return [_jsonable(v, where) for v in value.tolist()]
    if isinstance(value, Mapping):
        out = {}
        for k, v in value.items():
            if not isinstance(k, str):
                raise ModelError(f"{where}: mapping keys must be str, got {k!r}")
            out[k] = _jsonable(v, f"{where}.{k}")
        return out
    if isinstance(value, (list, tuple)):
        return [_jsonable(v, where) for v in value]
    raise ModelError(f"{where}: {type(value).__name__} is not JSON data (give numbers, "
                     "strings, lists and mappings)")


def _canonical(value: Any) -> str:
    return json.dumps(value, sort_keys=True, separators=(",", ":"), allow_nan=False)


def _digest(text: str, n: int = 20) -> str:
    return hashlib.sha256(text.encode("utf-8")).hexdigest()[:n]


def _function_name(function: Callable[..., Any]) -> str:
    module = getattr(function, "__module__", None)
    qual = getattr(function, "__qualname__", None)
    if not module or not qual or "<" in qual:
        raise ModelError("the item function must be a module-level function")
    return f"{module}:{qual}"


# ---------------------------------------------------------------------- plan
@dataclass(frozen=True)
class BatchItem:
    """One item of a batch.

    Attributes
    ----------
    index : int
        Position in the plan (0-based).
    key : str
        Stable hash of (function, parameters, seed, context, format version): the item's
        identity in the store.
    params : mapping
        The item's JSON parameters (read-only).
    seed : tuple
        ``(entropy, spawn_key)`` of the item's :class:`numpy.random.SeedSequence`, the
        ``index``-th child of the master seed.
    """

    index: int
    key: str
    params: Mapping[str, Any]
    seed: tuple[int, tuple[int, ...]]

    def seed_sequence(self) -> np.random.SeedSequence:
        """The item's seed sequence (a fresh object on every call)."""
        return np.random.SeedSequence(self.seed[0], spawn_key=self.seed[1])


@dataclass(frozen=True, eq=False)
class BatchPlan:
    """A batch: one item function applied to many parameter sets.

    Attributes
    ----------
    kind : str
        ``"montecarlo"``, ``"sweep"``, ``"identify"`` or a user's label.
    function : callable
        Module-level ``function(params, context, seed) -> mapping`` returning the item's
        results (finite or NaN floats, ints, bools, strings, or 1-D numeric sequences);
        ``seed`` is the item's :class:`numpy.random.SeedSequence`.
    items : tuple of BatchItem
    context : mapping
        JSON data shared by every item (the vehicle document, settings).
    master_seed : int
    warm : tuple of str
        Modules whose ``warm()`` compiles the kernels the items use (run once per worker).
    """

    kind: str
    function: Callable[..., Mapping[str, Any]]
    items: tuple[BatchItem, ...]
    context: Mapping[str, Any]
    master_seed: int
    warm: tuple[str, ...] = ()

    @property
    def function_name(self) -> str:
        """``module:qualname`` of the item function."""
        return _function_name(self.function)

    @property
    def keys(self) -> tuple[str, ...]:
        """Item keys in index order."""
        return tuple(it.key for it in self.items)


def item_seed(master_seed: int, index: int) -> tuple[int, tuple[int, ...]]:
    """``(entropy, spawn_key)`` of the ``index``-th child of ``SeedSequence(master_seed)``.

    Equal to ``SeedSequence(master_seed).spawn(index + 1)[index]`` (NumPy's spawning: the
    child keeps the entropy and appends its position to the spawn key), so an item's random
    streams do not depend on how many items there are or where they run.

    Parameters
    ----------
    master_seed : int
        Seed of the batch.
    index : int
        Position of the item in the plan.
    """
    return int(master_seed), (int(index),)


def make_plan(function: Callable[..., Mapping[str, Any]], params: Iterable[Mapping[str, Any]],
              *, context: Mapping[str, Any] | None = None, seed: int = 0,
              kind: str = "custom", warm: Sequence[str] = ()) -> BatchPlan:
    """Build a :class:`BatchPlan` from a list of parameter mappings.

    Parameters
    ----------
    function : callable
        Module-level ``function(params, context, seed) -> mapping`` (see :class:`BatchPlan`).
    params : iterable of mapping
        One JSON mapping per item.
    context : mapping, optional
        JSON data shared by every item.
    seed : int
        Master seed (non-negative); item i gets the i-th spawned child.
    kind : str
        A label stored in the manifest.
    warm : sequence of str
        Modules to warm on every worker.

    Returns
    -------
    BatchPlan

    Raises
    ------
    ModelError
        Non-JSON parameters or context, a negative or non-integer seed, duplicate items.
    """
    if not callable(function):
        raise ModelError("function must be callable")
    fname = _function_name(function)
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ModelError(f"seed must be a non-negative integer, got {seed!r}")
    ctx = _jsonable(dict(context or {}), "context")
    ctx_hash = _digest(_canonical(ctx))
    items = []
    seen: set[str] = set()
    for i, p in enumerate(params):
        if not isinstance(p, Mapping):
            raise ModelError(f"item {i}: parameters must be a mapping, got {type(p).__name__}")
        pj = _jsonable(dict(p), f"item {i}")
        s = item_seed(int(seed), i)
        key = _digest(_canonical({"v": FORMAT_VERSION, "f": fname, "p": pj, "c": ctx_hash,
                                  "s": [s[0], list(s[1])]}))
        if key in seen:
            raise ModelError(f"item {i} duplicates an earlier item")
        seen.add(key)
        items.append(BatchItem(i, key, MappingProxyType(pj), s))
    return BatchPlan(kind=str(kind), function=function, items=tuple(items),
                     context=MappingProxyType(ctx), master_seed=int(seed),
                     warm=tuple(str(w) for w in warm))


# ---------------------------------------------------------------------- item execution
def _result_value(name: str, value: Any) -> Any:
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        return float(value)
    if isinstance(value, str):
        return value
    arr = np.asarray(value)
    if arr.ndim == 1 and arr.dtype.kind in "biuf":
        return [float(v) for v in arr]
    raise TypeError(f"result {name!r}: {type(value).__name__} is not a scalar, string or "
                    "1-D numeric sequence")


def _execute(function: Callable[..., Mapping[str, Any]], index: int, key: str,
             params: Mapping[str, Any], context: Mapping[str, Any],
             seed: tuple[int, tuple[int, ...]]) -> dict[str, Any]:
    """Run one item; any Exception becomes an error row (KeyboardInterrupt propagates)."""
    row: dict[str, Any] = {"index": int(index), "key": key}
    for k, v in params.items():
        row[f"param_{k}"] = v if not isinstance(v, (list, dict)) else _canonical(v)
    t0 = time.perf_counter()
    caught: list[warnings.WarningMessage] = []
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            out = function(dict(params), context,
                           np.random.SeedSequence(seed[0], spawn_key=seed[1]))
        if not isinstance(out, Mapping):
            raise TypeError(f"the item function returned {type(out).__name__}, not a mapping")
        values = {}
        for k, v in out.items():
            if not isinstance(k, str) or k in _RESERVED or k.startswith("param_"):
                raise TypeError(f"result name {k!r} is reserved or not a string")
            values[k] = _result_value(k, v)
    except Exception as exc:  # recorded per item, the batch goes on
        row.update(status="error", error_type=type(exc).__name__,
                   error_message=(str(exc) or repr(exc))[:2000],
                   error_where=_where(exc))
    else:
        row.update(status="ok", error_type="", error_message="")
        row.update(values)
    msgs = list(dict.fromkeys(f"{w.category.__name__}: {w.message}" for w in caught))
    row["warnings"] = "; ".join(msgs)[:2000]
    row["wall_time"] = time.perf_counter() - t0
    return row


def _where(exc: BaseException) -> str:
    """``file:line in function`` of the innermost frame of the traceback."""
    tb = traceback.extract_tb(exc.__traceback__)
    if not tb:
        return ""
    f = tb[-1]
    return f"{Path(f.filename).name}:{f.lineno} in {f.name}"


# ---------------------------------------------------------------------- store
def _atomic_write_bytes(path: Path, data: bytes) -> None:
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


def _write_parquet(path: Path, rows: list[dict[str, Any]]) -> None:
    import pandas as pd

    _write_frame(path, pd.DataFrame(rows))


def _write_frame(path: Path, frame: Any) -> None:
    import pyarrow as pa
    import pyarrow.parquet as pq

    table = pa.Table.from_pandas(frame, preserve_index=False)
    sink = pa.BufferOutputStream()
    pq.write_table(table, sink)
    _atomic_write_bytes(path, sink.getvalue().to_pybytes())


class _Store:
    def __init__(self, out: Path):
        self.out = out
        self.parts = out / "parts"

    def prepare(self) -> None:
        try:
            self.parts.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise ModelError(f"cannot create the output folder {self.out}: {exc.strerror}") \
                from None
        # temporary files of a run killed mid-write
        for stale in self.parts.glob(".*.tmp"):
            with contextlib.suppress(OSError):
                stale.unlink()

    def part(self, key: str) -> Path:
        return self.parts / f"{key}.parquet"

    def status(self, keys: Iterable[str]) -> dict[str, str]:
        """Status ("ok"/"error") of each key that has a readable part file."""
        import pyarrow.parquet as pq

        found = {}
        for key in keys:
            p = self.part(key)
            if not p.exists():
                continue
            try:
                col = pq.read_table(p, columns=["status"]).column("status").to_pylist()
            except Exception:  # an unreadable part is simply rerun
                continue
            if col:
                found[key] = str(col[0])
        return found

    def write_part(self, row: dict[str, Any]) -> None:
        _write_parquet(self.part(row["key"]), [row])

    def consolidate(self, keys: Sequence[str]):
        import pandas as pd
        import pyarrow.parquet as pq

        frames = []
        for key in keys:
            p = self.part(key)
            if p.exists():
                with contextlib.suppress(Exception):
                    frames.append(pq.read_table(p).to_pandas())
        if frames:
            table = pd.concat(frames, ignore_index=True, sort=False)
            table = table.sort_values("index", kind="stable").reset_index(drop=True)
        else:
            table = pd.DataFrame({c: [] for c in _RESERVED})
        if len(table):
            _write_frame(self.out / "results.parquet", table)
        return table

    def write_manifest(self, plan: BatchPlan, extra: Mapping[str, Any]) -> None:
        doc = {
            "format": "ornithopter-batch",
            "version": FORMAT_VERSION,
            "kind": plan.kind,
            "function": plan.function_name,
            "master_seed": plan.master_seed,
            "context_hash": _digest(_canonical(dict(plan.context))),
            "n_items": len(plan.items),
            **extra,
            "items": [{"index": it.index, "key": it.key, "params": dict(it.params)}
                      for it in plan.items],
        }
        text = json.dumps(doc, indent=1, sort_keys=False, allow_nan=False)
        _atomic_write_bytes(self.out / "manifest.json", text.encode("utf-8"))


# ---------------------------------------------------------------------- results
@dataclass(frozen=True, eq=False)
class BatchResult:
    """The outcome of :func:`run_batch`.

    Attributes
    ----------
    kind : str
        The plan's kind.
    out : pathlib.Path
        The output folder.
    table : pandas.DataFrame
        The consolidated table (one row per finished item, index order): ``index``, ``key``,
        ``status``, ``error_type``, ``error_message``, ``wall_time`` [s], ``param_*`` and the
        item's results (``OUT/results.parquet``).
    n_items : int
        Items in the plan.
    n_run : int
        Items run in this call.
    n_skipped : int
        Items already finished in the store (not run again).
    n_failed : int
        Items whose row records an error.
    n_missing : int
        Items without a row (an interrupted run).
    wall_time : float
        Wall time of the run [s], cluster start-up and warm-up included.
    warm_time : float
        Cluster start-up and warm-up [s].
    workers : int
        Workers used (0 for a serial run).
    interrupted : bool
        The run was stopped by KeyboardInterrupt (the finished rows are kept).
    """

    kind: str
    out: Path
    table: Any
    n_items: int
    n_run: int
    n_skipped: int
    n_failed: int
    n_missing: int
    wall_time: float
    warm_time: float
    workers: int
    interrupted: bool = False

    @property
    def ok(self):
        """Rows of the items that succeeded."""
        return self.table[self.table["status"] == "ok"].reset_index(drop=True)

    @property
    def failed(self):
        """Rows of the items that failed (with ``error_type`` and ``error_message``)."""
        return self.table[self.table["status"] == "error"].reset_index(drop=True)


def read_results(out: str | os.PathLike[str]):
    """The consolidated table ``OUT/results.parquet`` of a finished batch (pandas).

    Raises
    ------
    ModelError
        When the folder holds no results table.

    Parameters
    ----------
    out : str or os.PathLike
        The batch's output folder.
    """
    import pandas as pd

    p = Path(out) / "results.parquet"
    if not p.is_file():
        raise ModelError(f"{out}: no results.parquet (not a batch output folder, or no item "
                         "has finished)")
    return pd.read_parquet(p)


# ---------------------------------------------------------------------- Dask
class _WorkerSetup:
    """Worker plugin: one thread each for BLAS / numba, then compile the kernels."""

    name = "ornithopter-batch-setup"

    def __init__(self, warm: Sequence[str]):
        self.warm = tuple(warm)

    def setup(self, worker: Any = None) -> None:
        _worker_setup(self.warm)


def _worker_setup(warm: Sequence[str], *, limit_threads: bool = True) -> dict[str, Any]:
    """Limit numba to one thread (BLAS is limited by the environment the worker was started
    with, :data:`THREAD_ENV`) and run the ``warm()`` of each module in ``warm``."""
    import importlib

    if limit_threads:
        with contextlib.suppress(Exception):
            import numba

            numba.set_num_threads(1)
    t0 = time.perf_counter()
    for name in warm:
        mod = importlib.import_module(name)
        fn = getattr(mod, "warm", None)
        if fn is not None:
            fn()
    return {"pid": os.getpid(), "warm_time": time.perf_counter() - t0}


@contextlib.contextmanager
def _client(scheduler: str | None, workers: int, warm: Sequence[str]):
    import dask
    from distributed import Client, LocalCluster

    cluster = None
    if scheduler is None:
        env = dict(dask.config.get("distributed.nanny.pre-spawn-environ", {}) or {})
        env.update(THREAD_ENV)
        # (the scheduler's small HTTP server, without the Bokeh dashboard, listens on the
        # loopback address; a busy default port only moves it)
        with dask.config.set({"distributed.nanny.pre-spawn-environ": env}), \
                warnings.catch_warnings():
            warnings.filterwarnings("ignore", message=r"Port \d+ is already in use")
            cluster = LocalCluster(processes=True, n_workers=workers, threads_per_worker=1,
                                   host="127.0.0.1", dashboard_address=None,
                                   env=dict(THREAD_ENV), silence_logs=40)
        client = Client(cluster)
    else:
        try:
            client = Client(scheduler, timeout="20s")
        except (OSError, TimeoutError, ValueError) as exc:
            raise ModelError(f"cannot connect to the Dask scheduler {scheduler!r}: "
                             f"{exc}") from None
    try:
        client.wait_for_workers(1, timeout=120)
        try:
            from distributed.diagnostics.plugin import WorkerPlugin

            class _Plugin(_WorkerSetup, WorkerPlugin):
                pass

            client.register_plugin(_Plugin(warm), name=_WorkerSetup.name)
        except Exception:  # an older scheduler: set up the current workers
            client.run(_worker_setup, tuple(warm))
        yield client
    finally:
        with contextlib.suppress(Exception):
            client.close()
        if cluster is not None:
            with contextlib.suppress(Exception):
                cluster.close()


# ---------------------------------------------------------------------- run
def run_batch(plan: BatchPlan, *, out: str | os.PathLike[str], scheduler: str | None = None,
              workers: int | None = None, serial: bool = False, resume: bool = True,
              retry_failed: bool = True,
              progress: Callable[[int, int], None] | None = None) -> BatchResult:
    """Run a batch plan, writing each item's row to Parquet as it completes.

    Parameters
    ----------
    plan : BatchPlan
        The items (:func:`make_plan`, or :func:`ornithopter.batch.montecarlo_plan` ...).
    out : path-like
        Output folder (created): ``manifest.json``, ``parts/<key>.parquet``,
        ``results.parquet`` (module docstring).
    scheduler : str, optional
        Address of an existing Dask scheduler (``"tcp://host:8786"``); default: start a
        ``LocalCluster(processes=True, threads_per_worker=1, host="127.0.0.1",
        dashboard_address=None)`` for this run.
    workers : int, optional
        Workers of the local cluster (default: the CPU count, at most the items to run).
    serial : bool
        Run in this process, without Dask (the reference for the parallel run).
    resume : bool
        Skip the items that already have a row in ``OUT/parts``.
    retry_failed : bool
        With ``resume``, run the items whose row records an error again.
    progress : callable, optional
        ``progress(done, total)`` after each item of this run.

    Returns
    -------
    BatchResult

    Raises
    ------
    ModelError
        Bad arguments, an unwritable folder, an unreachable scheduler.
    KeyboardInterrupt
        Re-raised after the finished rows are consolidated (nothing finished is lost).
    """
    t_start = time.perf_counter()
    if not isinstance(plan, BatchPlan):
        raise ModelError(f"plan must be a BatchPlan, got {type(plan).__name__}")
    if scheduler is not None and (not isinstance(scheduler, str) or not scheduler.strip()):
        raise ModelError(f"scheduler must be an address string, got {scheduler!r}")
    if scheduler is not None and serial:
        raise ModelError("give either scheduler or serial=True, not both")
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int)
                                or workers < 1):
        raise ModelError(f"workers must be a positive integer, got {workers!r}")
    if progress is not None and not callable(progress):
        raise ModelError("progress must be callable")
    store = _Store(Path(out))
    store.prepare()
    keys = plan.keys
    existing = store.status(keys) if resume else {}
    done_ok = {k for k, s in existing.items() if s == "ok" or not retry_failed}
    todo = [it for it in plan.items if it.key not in done_ok]
    store.write_manifest(plan, {"complete": False, "python": sys.version.split()[0],
                                "machine": platform.machine()})
    n_done = 0
    interrupted = False
    n_workers = 0
    warm_time = 0.0

    def record(row: dict[str, Any]) -> None:
        nonlocal n_done
        store.write_part(row)
        n_done += 1
        if progress is not None:
            progress(n_done, len(todo))

    try:
        if todo and serial:
            t0 = time.perf_counter()
            _worker_setup(plan.warm, limit_threads=False)
            warm_time = time.perf_counter() - t0
            for it in todo:
                record(_execute(plan.function, it.index, it.key, it.params, plan.context,
                                it.seed))
        elif todo:
            n_workers = workers or min(os.cpu_count() or 1, len(todo))
            t0 = time.perf_counter()
            with _client(scheduler, n_workers, plan.warm) as client:
                from distributed import as_completed

                n_workers = len(client.scheduler_info().get("workers", {})) or n_workers
                warm_time = time.perf_counter() - t0
                # (a list: scattering a dict would scatter each of its values)
                ctx = client.scatter([dict(plan.context)], broadcast=True, hash=False)[0]
                futures = {}
                for it in todo:
                    fut = client.submit(_execute, plan.function, it.index, it.key,
                                        dict(it.params), ctx, it.seed,
                                        key=f"ornithopter-{it.key}", pure=False)
                    futures[fut] = it
                try:
                    for fut in as_completed(futures):
                        it = futures[fut]
                        try:
                            row = fut.result()
                        except Exception as exc:  # e.g. KilledWorker
                            row = {"index": it.index, "key": it.key, "status": "error",
                                   "error_type": type(exc).__name__,
                                   "error_message": str(exc)[:2000], "wall_time": math.nan,
                                   **{f"param_{k}": v for k, v in it.params.items()}}
                        record(row)
                finally:
                    client.cancel(list(futures))
    except KeyboardInterrupt:
        interrupted = True
    table = store.consolidate(keys)
    n_failed = int((table["status"] == "error").sum()) if len(table) else 0
    n_rows = len(table)
    store.write_manifest(plan, {"complete": n_rows == len(keys) and not interrupted,
                                "n_ok": n_rows - n_failed, "n_failed": n_failed,
                                "n_missing": len(keys) - n_rows,
                                "python": sys.version.split()[0],
                                "machine": platform.machine()})
    result = BatchResult(kind=plan.kind, out=Path(out), table=table, n_items=len(keys),
                         n_run=n_done, n_skipped=len(plan.items) - len(todo),
                         n_failed=n_failed, n_missing=len(keys) - n_rows,
                         wall_time=time.perf_counter() - t_start, warm_time=warm_time,
                         workers=n_workers, interrupted=interrupted)
    if interrupted:
        raise KeyboardInterrupt(f"batch interrupted: {n_rows} of {len(keys)} items kept in "
                                f"{out}")
    return result

