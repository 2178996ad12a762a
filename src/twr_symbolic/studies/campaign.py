"""Campaigns: many closed-loop runs of the C loop, in blocks, on this process's threads
or as the tasks of a Dask distributed cluster.

A campaign is the runs ``(x0, yd, phid, *item)`` for each of its ``items``
``(settings, p, gains)``: one start and one set of references shared by all (sent to
the workers once), each run reduced (say to its metrics) where it ran. Its result is
the list of reduced runs in the order of the items, whatever the engine, the number of
workers or the blocks' order of completion: a seeded campaign is reproducible.

:class:`Threads` (the default) runs them on this process's threads
(:func:`twr_symbolic.runtime.cloop.run_many`). :class:`Dask` runs blocks of
:data:`BLOCK` runs as tasks of ``dask.distributed``: a ``LocalCluster`` of this
machine's cores (nothing to set up), or an existing cluster's scheduler by address.
The generated folder travels to the workers once, by content hash (a worker that has
it already keeps it); a block lost with its worker is run again by the scheduler, and
each block's result is kept once, by its index, so that no run is lost or counted
twice. With ``checkpoint`` a folder keeps each finished block (atomically), and a
campaign started again with the same runs takes them from there: a campaign survives
its client too.
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import hashlib
import io
import logging
import os
import pickle
import sys
import tarfile
import tempfile
import uuid
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

from ..errors import InputError, SettingsError, integer_setting
from ..runtime import artefacts, cloop

__all__ = ["BLOCK", "Dask", "Threads", "progress_to_stderr", "run", "run_batch", "session"]

#: Runs per task: large enough that a task's overhead (a few ms) is small against its
#: runs (10 s of a 1 kHz loop is ~6 ms), small enough to spread over the workers.
BLOCK = 64
_INSTALL = "pip install 'twr-symbolic[dask]'"
#: How long a client waits for a scheduler that does not answer.
CONNECT_TIMEOUT = "5s"


@dataclasses.dataclass(frozen=True)
class Threads:
    """This process's threads (default: one per core)."""

    threads: int | None = None

    def __post_init__(self):
        if self.threads is not None:
            integer_setting("threads", self.threads, 1, 1024)


@dataclasses.dataclass(frozen=True)
class Dask:
    """Tasks of a Dask distributed cluster: a ``LocalCluster`` of ``workers`` processes
    (default one per core), or the cluster whose scheduler is at ``scheduler``
    (``tcp://host:8786``). ``block`` runs a task; ``checkpoint`` a folder that keeps the
    finished blocks; ``progress`` called with a line as blocks finish."""

    scheduler: str | None = None
    workers: int | None = None
    block: int = BLOCK
    checkpoint: Path | None = None
    progress: Callable[[str], None] | None = None

    @property
    def cluster(self) -> tuple[str | None, int | None]:
        """What names the cluster: engines that differ in nothing else share a session's."""
        return self.scheduler, self.workers

    def __post_init__(self):
        if self.workers is not None:
            integer_setting("workers", self.workers, 1, 1024)
        integer_setting("block", self.block, 1, 10**6)
        if self.scheduler is not None and not str(self.scheduler).strip():
            raise SettingsError("the scheduler's address is empty")


def run(
    common: tuple, items: Sequence[tuple], reduce: Callable, *, engine=None, directory=None
) -> list:
    """The reduced runs ``reduce(cloop.run(*common, *item))`` of every item, in order.

    Parameters
    ----------
    common
        ``(x0, yd, phid)`` of every run.
    items
        ``(settings, p, gains)`` of each run.
    reduce
        A trajectory → what is kept; a module-level function (or a ``functools.partial``
        of one) for :class:`Dask`, whose workers receive it pickled.
    engine
        :class:`Threads` (default) or :class:`Dask`.
    directory
        The generated folder (default: the one found).
    """
    engine = _engine(engine)
    if isinstance(engine, Threads):
        runs = [(*common, *item) for item in items]
        return cloop.run_many(runs, reduce=reduce, threads=engine.threads, directory=directory)
    items = list(items)
    blocks = [(items[i : i + engine.block], reduce) for i in range(0, len(items), engine.block)]
    done = _on_dask(_run_block, common, blocks, engine, artefacts.artefacts(directory))
    return [result for block in done for result in block]


def run_batch(
    x0, p, yd, phid, settings, gains, *, gyro_noise=None, noise=None, engine=None, directory=None
) -> cloop.Batch:
    """:func:`twr_symbolic.runtime.cloop.run_batch` (its arguments, the same result) on
    the ``engine``: on :class:`Dask`, blocks of ``engine.block`` runs a task."""
    engine = _engine(engine)
    if isinstance(engine, Threads):
        return cloop.run_batch(
            x0, p, yd, phid, settings, gains, gyro_noise=gyro_noise, noise=noise,
            threads=engine.threads, directory=directory,
        )  # fmt: skip
    x0, p = np.atleast_2d(np.asarray(x0, dtype=float)), np.atleast_2d(np.asarray(p, dtype=float))
    rows = range(0, len(p), engine.block)

    def part(array, i):
        return None if array is None else np.asarray(array)[i : i + engine.block]

    blocks = [(part(x0, i), part(p, i), part(gyro_noise, i), part(noise, i)) for i in rows]
    done = _on_dask(_batch_block, (yd, phid, settings, gains), blocks, engine,
                    artefacts.artefacts(directory))  # fmt: skip
    return cloop.Batch(
        *(np.concatenate([getattr(b, f) for b in done]) for f in cloop.Batch._fields)
    )


def _engine(engine):
    engine = Threads() if engine is None else engine
    if not isinstance(engine, (Threads, Dask)):
        raise SettingsError(f"engine must be a Threads or a Dask, got {engine!r}")
    return engine


#: The clients of the sessions open (:func:`session`), by :attr:`Dask.cluster`.
_OPEN: dict = {}


@contextlib.contextmanager
def session(engine):
    """Keeps a :class:`Dask` engine's cluster and client (yielded) for the campaigns run
    inside, on that engine or any other of the same :attr:`~Dask.cluster` (one cluster
    for a study's scenarios); nothing (``None``) for :class:`Threads`."""
    if not isinstance(engine, Dask):
        yield None
        return
    if engine.cluster in _OPEN:
        yield _OPEN[engine.cluster]
        return
    with _client(_distributed(), engine) as client:
        _OPEN[engine.cluster] = client
        try:
            yield client
        finally:
            del _OPEN[engine.cluster]


def _distributed():
    try:
        import distributed
    except ImportError:
        raise InputError(f"a campaign on Dask needs dask.distributed: {_INSTALL}") from None
    return distributed


def _folder_payload(folder: Path) -> tuple[str, bytes]:
    """(content hash, the folder as a tar archive): what a worker rebuilds it from (made
    once for each state of the folder's files)."""
    files = sorted(p for p in Path(folder).rglob("*") if p.is_file())
    return _archive(str(folder), tuple((str(p), p.stat().st_mtime_ns, p.stat().st_size)
                                       for p in files))  # fmt: skip


@functools.lru_cache(maxsize=4)
def _archive(folder: str, _stamp: tuple) -> tuple[str, bytes]:
    folder = Path(folder)
    buffer = io.BytesIO()
    with tarfile.open(fileobj=buffer, mode="w") as tar:
        for path in sorted(p for p in folder.rglob("*") if p.is_file()):
            if "__pycache__" not in path.parts:
                tar.add(path, arcname=str(path.relative_to(folder)))
    data = buffer.getvalue()
    return hashlib.sha256(data).hexdigest(), data


@functools.cache
def _worker_folder(digest: str, data: bytes) -> str:
    """The generated folder on this worker: unpacked once per content, in a folder
    named by its hash (atomically: a rename)."""
    root = Path(tempfile.gettempdir()) / "twr-symbolic-folders"
    target = root / digest[:32]
    if not (target / "manifest.json").is_file():
        root.mkdir(parents=True, exist_ok=True)
        partial = Path(tempfile.mkdtemp(prefix=f".{digest[:12]}.", dir=root))
        with tarfile.open(fileobj=io.BytesIO(data)) as tar:
            tar.extractall(partial, filter="data")
        try:
            partial.rename(target)
        except OSError:  # another worker of this machine was first
            pass
    return str(target)


def _given(value):
    """A value the scheduler keeps as a task (see :func:`_on_dask`)."""
    return value


def _run_block(folder: tuple[str, bytes], common: tuple, block: tuple) -> list:
    """One task of :func:`run`: a block's runs on the worker, one thread (a worker
    process is a core)."""
    items, reduce = block
    runs = [(*common, *item) for item in items]
    return cloop.run_many(runs, reduce=reduce, threads=1, directory=_worker_folder(*folder))


def _batch_block(folder: tuple[str, bytes], common: tuple, block: tuple) -> cloop.Batch:
    """One task of :func:`run_batch`: a block of its rows."""
    (yd, phid, settings, gains), (x0, p, gyro_noise, noise) = common, block
    return cloop.run_batch(x0, p, yd, phid, settings, gains, gyro_noise=gyro_noise, noise=noise,
                           threads=1, directory=_worker_folder(*folder))  # fmt: skip


def _campaign_key(task, common, blocks, digest: str) -> str:
    """A hash of everything that makes the campaign's results."""
    h = hashlib.sha256(f"{task.__name__} {digest}".encode())
    h.update(pickle.dumps((common, blocks), protocol=4))
    return h.hexdigest()[:16]


def _on_dask(task, common, blocks: list, engine: Dask, folder: Path) -> list:
    """``task(folder, common, block)`` of every block, in the blocks' order."""
    distributed = _distributed()
    if not blocks:
        return []
    digest, data = _folder_payload(folder)
    key = _campaign_key(task, common, blocks, digest)
    done = _read_checkpoint(engine.checkpoint, key, len(blocks))
    say = engine.progress or (lambda line: None)
    if len(done) < len(blocks):
        cloop.library(folder)  # compiled once here: the workers of this machine share it
        opened = _OPEN.get(engine.cluster)
        with contextlib.nullcontext(opened) if opened else _client(distributed, engine) as client:
            # Held by the scheduler as tasks, not scattered: a worker lost with them is no
            # data lost (the scheduler runs them again), and each travels once a worker.
            # Keys of this submission alone: the same campaign again is new tasks, never
            # ones the scheduler may still be forgetting.
            tag = f"{key}-{uuid.uuid4().hex[:8]}"
            payload = client.submit(_given, (digest, data), key=f"twr-folder-{tag}")
            shared = client.submit(_given, common, key=f"twr-common-{tag}")
            futures = {
                client.submit(task, payload, shared, blocks[i], key=f"twr-block-{tag}-{i}"): i
                for i in range(len(blocks)) if i not in done
            }  # fmt: skip
            workers = len(client.scheduler_info()["workers"])
            say(f"{len(blocks)} blocks ({len(done)} from the checkpoint) "
                f"on {workers} worker{'' if workers == 1 else 's'}")  # fmt: skip
            for future in distributed.as_completed(futures):
                i = futures[future]
                done[i] = future.result()  # by its index: a block run again counts once
                _write_checkpoint(engine.checkpoint, key, i, done[i])
                say(f"{len(done)}/{len(blocks)} blocks")
    else:
        say(f"{len(blocks)} blocks, all from the checkpoint")
    return [done[i] for i in range(len(blocks))]


class _client:
    """A Client of the engine's scheduler, or of a LocalCluster started (and closed) here."""

    def __init__(self, distributed, engine: Dask):
        self.distributed, self.engine = distributed, engine
        self.cluster = self.client = None

    def __enter__(self):
        d, engine = self.distributed, self.engine
        if engine.scheduler is None:
            # ":0": any free port for the scheduler's HTTP endpoints (8787 may be taken)
            self.cluster = d.LocalCluster(
                n_workers=engine.workers or os.cpu_count() or 1, threads_per_worker=1,
                processes=True, dashboard_address=":0", silence_logs=logging.CRITICAL,
            )  # fmt: skip
            self.client = d.Client(self.cluster)
        else:
            try:
                self.client = d.Client(engine.scheduler, timeout=CONNECT_TIMEOUT)
            except (OSError, TimeoutError) as exc:
                raise InputError(
                    f"no Dask scheduler answers at {engine.scheduler}: {exc}"
                ) from None
        return self.client

    def __exit__(self, *exc):
        self.client.close()
        if self.cluster is not None:
            self.cluster.close()
        return False


def _checkpoint_file(folder: Path, key: str, i: int) -> Path:
    return Path(folder) / f"campaign-{key}-block-{i:06d}.pickle"


def _read_checkpoint(folder: Path | None, key: str, blocks: int) -> dict[int, list]:
    """The blocks of this campaign a checkpoint folder holds."""
    if folder is None:
        return {}
    folder = Path(folder)
    if folder.exists() and not folder.is_dir():
        raise InputError(f"the checkpoint {folder} is a file, not a folder")
    done = {}
    for i in range(blocks):
        path = _checkpoint_file(folder, key, i)
        if path.is_file():
            done[i] = pickle.loads(path.read_bytes())
    return done


def _write_checkpoint(folder: Path | None, key: str, i: int, result: list) -> None:
    if folder is None:
        return
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    path = _checkpoint_file(folder, key, i)
    partial = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    partial.write_bytes(pickle.dumps(result, protocol=4))
    os.replace(partial, path)  # a block is there whole or not at all


def progress_to_stderr(line: str) -> None:
    """A campaign's progress, one line at a time on standard error."""
    print(f"campaign: {line}", file=sys.stderr, flush=True)
