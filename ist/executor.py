"""Where the transfer populations run: one after another in this process, or as tasks on Ray.

The transfer stage splits each method's runs (levels x seeds) into ``transfer.shards``
populations (:func:`split`), describes each as a :class:`ShardJob`, and hands the list to
:func:`run_shards`, which returns every shard's result rows in order; :func:`merge` puts them
back in plan order. ``params.yaml``'s ``executor`` group picks where the shards run:

* ``kind: local``: one after another in the stage's process, each writing its own checkpoint
  file through ``ist.sac``'s loop (the stage before shards were, with one shard).
* ``kind: ray``: each shard is one Ray task (``num_cpus`` CPUs reserved), on a
  fresh local Ray (``address: null``) or a running cluster (``auto``, ``HOST:PORT``). Nodes share
  no filesystem: the skill networks travel to the tasks as bytes (:func:`pack_dirs`), and the
  task, a Ray generator, trains in a thread while it watches its local checkpoint file and yields
  the file's bytes whenever ``ist.sac`` rewrites it (at most every ``checkpoint_seconds``), then
  its last checkpoint and its result rows. The driver stores each shard's latest checkpoint
  where a local run keeps it (``ShardJob.checkpoint``), so a stage stopped in any way (Ctrl-C, a
  killed driver, a lost node) resumes every shard from its last checkpoint when run again: the
  driver ships the stored bytes to the new task, which resumes from them. A task lost to the
  cluster (its node died) is resubmitted from its latest checkpoint up to ``retries`` times; an
  error raised by the training itself stops the stage.

Either way one function trains a shard (:func:`run_shard`) and its rows are plain data: the
trained member is returned as ``policy`` (:func:`ist.transfer.policy_state`: the actor's state
dict and sizes) instead of the agent object, so local and Ray results have one structure and
the stage one code path. :func:`run_shard` sets torch's threads to ``transfer.threads`` (a
tracked param) for the shard, wherever it runs, so a shard gives the same episodes on either
executor on the same kind of machine, under any ``executor`` settings (tested at the defaults).
"""

from __future__ import annotations

import hashlib
import os
import signal
import tempfile
import threading
import time
from contextlib import contextmanager
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Callable, Iterator, Sequence, TypeVar

from ist.params import EXECUTOR_KINDS, ParamError

T = TypeVar("T")
POLL_SECONDS = 0.5  # how often a Ray task looks at its checkpoint file


# ----------------------------------------------------------------------------- plan -> shards -> plan


def split(items: Sequence[T], shards: int) -> list[list[T]]:
    """``items`` in ``shards`` contiguous parts, as even as possible (the first ``len % shards`` one longer).

    >>> split([1, 2, 3, 4, 5], 2)
    [[1, 2, 3], [4, 5]]
    """
    if isinstance(shards, bool) or not isinstance(shards, int) or not 1 <= shards <= len(items):
        raise ParamError(f"transfer.shards must be an integer in [1, {len(items)}] (the runs to split), got {shards!r}")
    size, extra = divmod(len(items), shards)
    parts, start = [], 0
    for i in range(shards):
        end = start + size + (i < extra)
        parts.append(list(items[start:end]))
        start = end
    return parts


def merge(parts: Sequence[Sequence[T]]) -> list[T]:
    """The inverse of :func:`split`: the parts' items, in order."""
    return [x for part in parts for x in part]


# ----------------------------------------------------------------------------- what runs where


@dataclass
class ShardJob:
    """One population: ``ist.transfer.run_population(method, runs, tp, **dirs, **kwargs)``.

    ``dirs`` maps run_population's directory keywords (``skills_dir``, ``diayn_dir``) to the local
    directories they read; a Ray task receives their files as bytes and reads its own copy.
    ``kwargs`` are further keywords (``device``, ``compile``, ...), picklable. ``checkpoint`` is
    where this shard's resumable checkpoint lives on the stage's machine (None: no checkpoint);
    ``label`` names the shard in progress lines.
    """

    method: str
    runs: list[tuple[str, dict, int]]
    tp: dict
    checkpoint: Path | None = None
    dirs: dict[str, str] = field(default_factory=dict)
    kwargs: dict[str, Any] = field(default_factory=dict)
    label: str = ""


def shard_jobs(method: str, plan: Sequence[tuple[str, dict, int]], tp: dict, *, dirs: dict[str, str] | None = None,
               kwargs: dict[str, Any] | None = None,
               checkpoint: Callable[[list], Path | None] = lambda runs: None) -> list[ShardJob]:
    """The plan's runs in ``tp['shards']`` contiguous shards, one :class:`ShardJob` each.

    ``checkpoint(runs)`` gives a shard's checkpoint path (the stage keys it by the shard's runs
    and params: ``ist.pipeline.checkpoint_path``). Labels read ``ist x3`` or ``ist x5 (1/2)``.
    """
    parts = split(list(plan), tp.get("shards", 1))
    return [ShardJob(method, runs, tp, checkpoint=checkpoint(runs), dirs=dict(dirs or {}), kwargs=dict(kwargs or {}),
                     label=f"{method} x{len(runs)}" + (f" ({i + 1}/{len(parts)})" if len(parts) > 1 else ""))
            for i, runs in enumerate(parts)]


def remove_checkpoints(jobs: Sequence[ShardJob]) -> None:
    """Delete the jobs' checkpoint files (once the stage's outputs are written)."""
    for job in jobs:
        if job.checkpoint is not None:
            Path(job.checkpoint).unlink(missing_ok=True)


@dataclass(frozen=True)
class ExecutorConfig:
    """params.yaml's ``executor`` group (ist.params checks it; see params.yaml for each key)."""

    kind: str = "local"
    address: str | None = None
    num_cpus: int | str = "auto"
    object_store_memory: int | None = None
    retries: int = 2
    checkpoint_seconds: float = 60.0

    def __post_init__(self) -> None:
        if self.kind not in EXECUTOR_KINDS:
            raise ParamError(f"executor.kind must be one of {', '.join(EXECUTOR_KINDS)}; got {self.kind!r}")


def run_shard(job: ShardJob, *, dirs: dict[str, str] | None = None, checkpoint_path: str | Path | None = None,
              progress: str | None = None) -> list[dict[str, Any]]:
    """Train one shard (``dirs`` replaces ``job.dirs``: a task's copies) and return its rows as plain data.

    The shard trains with ``job.tp["threads"]`` torch threads (``transfer.threads``), restored after.
    Each row is run_population's, with ``policy`` (:func:`ist.transfer.policy_state`) in place of
    the ``agent`` object.
    """
    from ist import transfer

    with torch_threads(job.tp["threads"]):
        rows = transfer.run_population(job.method, job.runs, job.tp, **(job.dirs if dirs is None else dirs),
                                       **job.kwargs, checkpoint_path=checkpoint_path, progress=progress)
    out = []
    for row in rows:
        row = dict(row)
        row["policy"] = transfer.policy_state(row.pop("agent"))
        out.append(row)
    return out


def run_shards(jobs: Sequence[ShardJob], executor: ExecutorConfig | dict | None = None, *,
               on_checkpoint: Callable[[int, Path], None] | None = None,
               log: Callable[[str], None] = print) -> list[list[dict[str, Any]]]:
    """Run every job with the executor (``params['executor']``) and return their rows, job by job, in order.

    ``on_checkpoint(i, path)`` is called on the driver each time a Ray task's checkpoint of job
    ``i`` has been stored at ``path`` (a local run writes its checkpoint itself and never calls it).
    """
    cfg = executor if isinstance(executor, ExecutorConfig) else ExecutorConfig(**(executor or {}))
    if not jobs:
        return []
    if cfg.kind == "local":
        return _run_local(jobs)
    return _run_ray(jobs, cfg, on_checkpoint, log)


def _run_local(jobs: Sequence[ShardJob]) -> list[list[dict[str, Any]]]:
    return [run_shard(job, checkpoint_path=job.checkpoint, progress=job.label or None) for job in jobs]


@contextmanager
def torch_threads(n: int) -> Iterator[None]:
    """torch's intra-op threads set to ``n`` for the block, then restored."""
    import torch

    before = torch.get_num_threads()
    torch.set_num_threads(int(n))
    try:
        yield
    finally:
        torch.set_num_threads(before)


# ----------------------------------------------------------------------------- files as bytes


def pack_dirs(dirs: dict[str, str]) -> dict[str, dict[str, bytes]]:
    """Every file under each directory, as ``{keyword: {relative path: bytes}}`` (missing directories: empty)."""
    packed = {}
    for key, d in dirs.items():
        root = Path(d)
        files = sorted(p for p in root.rglob("*") if p.is_file()) if root.is_dir() else []
        packed[key] = {p.relative_to(root).as_posix(): p.read_bytes() for p in files}
    return packed


def unpack_dirs(packed: dict[str, dict[str, bytes]], root: str | Path) -> dict[str, str]:
    """Write :func:`pack_dirs`'s files under ``root/<keyword>/`` and return the keyword -> directory map."""
    dirs = {}
    for key, files in packed.items():
        d = Path(root) / key
        d.mkdir(parents=True, exist_ok=True)
        for rel, data in files.items():
            target = d / rel
            if d.resolve() not in target.resolve().parents:
                raise ValueError(f"refusing to write {rel!r} outside {d}")
            target.parent.mkdir(parents=True, exist_ok=True)
            target.write_bytes(data)
        dirs[key] = str(d)
    return dirs


def package_digest() -> str:
    """A digest of the ``ist`` package's Python files: a task refuses to train with code other than the driver's."""
    import ist

    root = Path(ist.__file__).resolve().parent
    h = hashlib.sha1()
    for f in sorted(root.rglob("*.py")):
        h.update(f.relative_to(root).as_posix().encode() + b"\0" + f.read_bytes() + b"\0")
    return h.hexdigest()


# ----------------------------------------------------------------------------- the Ray task


class _FileWatcher:
    """Sees each new version of a file that is replaced atomically (``ist.io.save_torch``: a rename)."""

    def __init__(self, path: Path):
        self.path = path
        self.seen = self._stamp()

    def _stamp(self) -> tuple | None:
        try:
            st = self.path.stat()
        except FileNotFoundError:
            return None
        return st.st_ino, st.st_mtime_ns, st.st_size

    def changed(self) -> bool:
        stamp = self._stamp()
        return stamp is not None and stamp != self.seen

    def read(self) -> bytes | None:
        """The current version's bytes (a complete file: an open file survives its replacement)."""
        try:
            with open(self.path, "rb") as f:
                st = os.fstat(f.fileno())
                data = f.read()
        except FileNotFoundError:
            return None
        self.seen = (st.st_ino, st.st_mtime_ns, st.st_size)
        return data


def _shard_task(job: ShardJob, files: dict[str, dict[str, bytes]], checkpoint: bytes | None,
                checkpoint_seconds: float, digest: str) -> Iterator[tuple[str, Any]]:
    """The body of a shard's Ray task: yields ``("started", "host pid N")``, then ``("checkpoint", bytes)`` as
    they are written, then ``("result", rows)``.

    Training runs in a thread (a generator cannot yield from inside run_population; run_shard sets
    its torch threads); this one polls the local checkpoint file.
    """
    import socket

    yield "started", f"{socket.gethostname()} pid {os.getpid()}"
    if digest != package_digest():
        raise RuntimeError(f"the ist code on {socket.gethostname()} differs from the driver's: install the same "
                           "commit on every node (README, 'Running on a cluster')")
    with tempfile.TemporaryDirectory(prefix="ist-shard-") as tmp:
        dirs = unpack_dirs(files, Path(tmp) / "inputs")
        ckpt = Path(tmp) / "checkpoint.pt"
        if checkpoint is not None:
            ckpt.write_bytes(checkpoint)
        box: dict[str, Any] = {}

        def train() -> None:
            try:
                box["rows"] = run_shard(job, dirs=dirs, checkpoint_path=ckpt)
            except BaseException as e:  # noqa: BLE001 - handed to the task's thread, which raises it
                box["error"] = e

        watcher = _FileWatcher(ckpt)
        worker = threading.Thread(target=train, name=f"ist-shard {job.label}", daemon=True)
        worker.start()
        last_sent = -float("inf")
        while worker.is_alive():
            worker.join(POLL_SECONDS)
            if worker.is_alive() and watcher.changed() and time.monotonic() - last_sent >= checkpoint_seconds:
                data = watcher.read()
                if data is not None:
                    last_sent = time.monotonic()
                    yield "checkpoint", data
        if "error" in box:
            raise box["error"]
        if watcher.changed():  # the finished checkpoint: a rerun after a lost driver only re-evaluates
            data = watcher.read()
            if data is not None:
                yield "checkpoint", data
        yield "result", box["rows"]


# ----------------------------------------------------------------------------- the Ray driver


@contextmanager
def ray_session(cfg: ExecutorConfig) -> Iterator[Any]:
    """The ``ray`` module, connected: a Ray already initialised in this process is used as it is;
    ``address: null`` starts a fresh local instance (never one left running on the machine) and shuts
    it down after; otherwise the cluster at ``address`` is joined. Ctrl-C and SIGTERM keep the
    handlers the stage had (``ray.init`` installs its own)."""
    try:
        import ray
    except ImportError:
        raise ParamError("executor.kind: ray needs the ray package (pip install 'ray>=2.61', "
                         "or pip install -e '.[test]')") from None
    if ray.is_initialized():
        yield ray
        return
    handlers = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    if cfg.address is None:
        ray.init(address="local", object_store_memory=cfg.object_store_memory, include_dashboard=False,
                 log_to_driver=True)
    else:
        ray.init(address=cfg.address, log_to_driver=True)
    if threading.current_thread() is threading.main_thread():
        for s, h in handlers.items():
            signal.signal(s, h)
    try:
        yield ray
    finally:
        ray.shutdown()


def task_cpus(cfg: ExecutorConfig, threads: int) -> int:
    """CPUs Ray reserves for a task: ``num_cpus``, or for ``auto`` the shard's torch threads (``transfer.threads``)."""
    return int(threads if cfg.num_cpus == "auto" else cfg.num_cpus)


def _run_ray(jobs: Sequence[ShardJob], cfg: ExecutorConfig, on_checkpoint, log) -> list[list[dict[str, Any]]]:
    from ist.io import atomic_path

    with ray_session(cfg) as ray:
        cpus = task_cpus(cfg, jobs[0].tp["threads"])
        largest = max((node["Resources"].get("CPU", 0) for node in ray.nodes() if node.get("Alive")), default=0)
        if cpus > largest:  # Ray would wait for such a node forever
            raise ParamError(f"each shard's Ray task needs {cpus} CPUs (executor.num_cpus: {cfg.num_cpus}, "
                             f"transfer.threads: {jobs[0].tp['threads']}), but the largest node has {largest:g}: "
                             "lower transfer.threads or set executor.num_cpus")
        task = ray.remote(_shard_task).options(num_cpus=cpus, max_retries=0)
        digest = package_digest()
        packed: dict[tuple, Any] = {}  # one object a distinct set of directories, shared by the shards
        results: list[list[dict] | None] = [None] * len(jobs)
        attempts = [0] * len(jobs)
        running: dict[Any, int] = {}
        n = len(jobs)

        def submit(i: int) -> None:
            job = jobs[i]
            key = tuple(sorted(job.dirs.items()))
            if key not in packed:
                packed[key] = ray.put(pack_dirs(job.dirs))
            ck = job.checkpoint.read_bytes() if job.checkpoint is not None and job.checkpoint.exists() else None
            attempts[i] += 1
            log(f"{job.label or job.method}: shard {i + 1}/{n} on Ray ({cpus} CPU, {job.tp['threads']} torch threads), "
                + (f"resuming from its checkpoint ({len(ck) / 1e6:.1f} MB)" if ck else "from the start"))
            running[task.remote(replace(job, checkpoint=None), packed[key], ck, cfg.checkpoint_seconds, digest)] = i

        try:
            for i in range(n):
                submit(i)
            while running:
                ready, _ = ray.wait(list(running), num_returns=1, timeout=1.0)
                for gen in ready:
                    i = running[gen]
                    try:
                        kind, payload = ray.get(next(gen))
                    except StopIteration:
                        del running[gen]
                        if results[i] is None:
                            raise RuntimeError(f"shard {i + 1}/{n}: its task ended without a result") from None
                        continue
                    except ray.exceptions.RayTaskError as e:  # the training itself failed: stop the stage
                        del running[gen]
                        cause = getattr(e, "cause", None)
                        raise (cause if isinstance(cause, BaseException) else e) from None
                    except ray.exceptions.RayError as e:  # the task was lost (node or worker died)
                        del running[gen]
                        if attempts[i] > cfg.retries:
                            raise RuntimeError(f"shard {i + 1}/{n} was lost {attempts[i]} times (executor.retries="
                                               f"{cfg.retries}); its last checkpoint is kept: {e}") from None
                        log(f"shard {i + 1}/{n} was lost ({type(e).__name__}); resubmitting it")
                        submit(i)
                        continue
                    if kind == "started":
                        log(f"{jobs[i].label or jobs[i].method}: shard {i + 1}/{n} started on {payload}")
                    elif kind == "checkpoint":
                        if jobs[i].checkpoint is not None:
                            atomic_path(jobs[i].checkpoint, lambda tmp, data=payload: Path(tmp).write_bytes(data))
                            if on_checkpoint is not None:
                                on_checkpoint(i, jobs[i].checkpoint)
                    else:
                        results[i] = payload
                        log(f"{jobs[i].label or jobs[i].method}: shard {i + 1}/{n} done")
        finally:
            for gen in running:  # interrupted or failed: leave no task training on the cluster
                try:
                    ray.cancel(gen, force=True)
                except Exception:  # noqa: BLE001 - cancelling is best effort
                    pass
        return results  # type: ignore[return-value]
