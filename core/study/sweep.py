"""Sweeps: a grid std x period x seeds on one channel, simulated, screened and stored in batches.

A sweep is resumable: every trial has a stable key (:meth:`TrialSpec.key`), the keys already in
the store are skipped before anything is simulated, and each batch is stored in one transaction,
so a sweep killed at any moment loses at most the batches in flight and a rerun completes it
without duplicates.

Batches run in this process (the default plant's kernel is already parallel over trials), in
``workers`` local processes, or on a Dask distributed cluster (``scheduler`` address). Workers
simulate, screen and encode (with the store's ``store.trials.prepare_batch``, handed over by
reference: this module never imports the store); only the main process writes to the store.
"""

from __future__ import annotations

import itertools
import signal
import time
from collections.abc import Callable, Iterable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from functools import lru_cache
from typing import Any

from lim.core.base.errors import BadInput, LimError
from lim.core.base.names import COMBINED, check_name
from lim.core.base.ports import SweepStore
from lim.core.base.trial import InputDesign, TrialSpec
from lim.core.plant import load_plant, plant_failure
from lim.core.screening.screen import load_criteria, screen
from lim.core.sim.simulate import simulate_trials

#: How long a sweep on a Dask cluster waits for a live worker by default [s].
DASK_WORKER_TIMEOUT_S = 30.0


@dataclass(frozen=True)
class SweepGrid:
    """The trials of a sweep on one channel.

    Parameters
    ----------
    channel : str
        The input varied (a channel of the plant).
    stds : tuple of float
        Standard deviations of the input deviation, in the input's unit.
    periods_s : tuple of float
        Change periods [s].
    seeds : int
        Seeds per cell: ``first_seed .. first_seed + seeds - 1``.
    duration_s, dt_s : float
        Trial duration and simulation step [s].
    signal : str
        Input kind, ``"blwn"``, ``"rbs"`` or ``"prbs"``.
    first_seed : int
    """
    channel: str
    stds: tuple[float, ...]
    periods_s: tuple[float, ...]
    seeds: int
    duration_s: float
    dt_s: float = 0.1
    signal: str = "blwn"
    first_seed: int = 0

    def __post_init__(self) -> None:
        check_name("channel", self.channel)
        if self.channel == COMBINED:
            raise BadInput(f"a sweep varies one input, not {COMBINED!r}", param="channel",
                           value=self.channel)
        if self.seeds < 1:
            raise BadInput(f"must be at least 1, got {self.seeds!r}", param="seeds",
                           value=self.seeds)
        if not self.stds:
            raise BadInput("give at least one value", param="stds")
        if not self.periods_s:
            raise BadInput("give at least one value", param="periods_s")

    def specs(self) -> list[TrialSpec]:
        """Every trial of the grid, cell by cell (std, then period, then seed)."""
        return [TrialSpec(self.channel, (InputDesign(self.channel, s, p, self.signal),),
                          self.first_seed + k, self.duration_s, self.dt_s)
                for s, p in itertools.product(self.stds, self.periods_s)
                for k in range(self.seeds)]

    def settings(self) -> dict:
        """The grid as a JSON-serialisable dict (stored with the campaign)."""
        return {"channel": self.channel, "stds": list(self.stds),
                "periods_s": list(self.periods_s), "seeds": self.seeds,
                "duration_s": self.duration_s, "dt_s": self.dt_s, "signal": self.signal,
                "first_seed": self.first_seed}


COMBINED_SEED_OFFSET = 1_000_000
"""Combined trials draw seeds from ``first_seed`` + this on, so their input sequences never
repeat those of the channel trials (same seed, same stream, per input); the batch's
validation trials and ``lim-core sweep --channel both`` alike."""


@dataclass(frozen=True)
class CombinedGrid:
    """Combined trials (channel :data:`~lim.core.base.names.COMBINED`): every input varies at
    once, each by its own design, as the batch's validation trials.

    Parameters
    ----------
    stds, periods_s : dict
        Input name -> standard deviation (the input's unit) and change period [s]; every
        input of the plant.
    seeds : int
        Trials: seeds ``COMBINED_SEED_OFFSET + first_seed ..`` (the batch's combined
        validation trials for the same ``first_seed``).
    duration_s, dt_s, signal, first_seed
        As :class:`SweepGrid`.

    Examples
    --------
    >>> grid = CombinedGrid({"n": 0.8, "delta": 2.0}, {"n": 20.0, "delta": 2.0}, 3, 200.0)
    >>> [s.seed for s in grid.specs()], grid.specs()[0].channel
    ([1000000, 1000001, 1000002], 'both')
    """
    stds: dict
    periods_s: dict
    seeds: int
    duration_s: float
    dt_s: float = 0.1
    signal: str = "blwn"
    first_seed: int = 0

    def __post_init__(self) -> None:
        if self.seeds < 1:
            raise BadInput(f"must be at least 1, got {self.seeds!r}", param="seeds",
                           value=self.seeds)
        if not self.stds:
            raise BadInput("give every input's value", param="stds")
        if set(self.stds) != set(self.periods_s):
            raise BadInput(f"give a period for every input with a std ({', '.join(self.stds)})"
                           f", got {', '.join(self.periods_s) or 'none'}", param="periods_s")

    @property
    def channel(self) -> str:
        """:data:`~lim.core.base.names.COMBINED`, the channel of every trial."""
        return COMBINED

    def specs(self) -> list[TrialSpec]:
        """The combined trials, seed by seed."""
        designs = tuple(InputDesign(i, float(self.stds[i]), float(self.periods_s[i]),
                                    self.signal) for i in self.stds)
        return [TrialSpec(COMBINED, designs, COMBINED_SEED_OFFSET + self.first_seed + k,
                          self.duration_s, self.dt_s) for k in range(self.seeds)]

    def settings(self) -> dict:
        """The grid as a JSON-serialisable dict (stored with the campaign)."""
        return {"channel": COMBINED, "stds": dict(self.stds),
                "periods_s": dict(self.periods_s), "seeds": self.seeds,
                "duration_s": self.duration_s, "dt_s": self.dt_s, "signal": self.signal,
                "first_seed": self.first_seed}


@dataclass
class CellSummary:
    """Acceptance of one (channel, std, period) cell."""
    channel: str
    std: float
    period_s: float
    trials: int = 0
    accepted: int = 0

    @property
    def acceptance(self) -> float:
        """Share of the cell's trials that passed screening, 0..1."""
        return self.accepted / self.trials if self.trials else 0.0

    def to_dict(self) -> dict:
        return {"channel": self.channel, "std": self.std, "period_s": self.period_s,
                "trials": self.trials, "accepted": self.accepted,
                "acceptance": self.acceptance}


@dataclass
class SweepReport:
    """What a sweep did: trials simulated now, skipped as already stored, and elapsed time."""
    simulated: int = 0
    skipped: int = 0
    failed: int = 0
    cancelled: bool = False
    elapsed_s: float = 0.0
    trial_ids: list[int] = field(default_factory=list)


@dataclass(frozen=True)
class _Job:
    plant_ref: str | None
    criteria_path: str | None
    specs: tuple[TrialSpec, ...]
    prepare: Callable[[list, list, str, str], list]


@lru_cache(maxsize=4)
def _plant(ref: str | None):
    # Loaded once per worker process: a plant's construction may compile its kernel.

    return load_plant(ref)


@lru_cache(maxsize=4)
def _criteria(path: str | None, plant_ref: str | None):

    return load_criteria(path, _plant(plant_ref).info())


def simulate_batch(job: _Job) -> tuple[list, list, str, str]:
    """Simulate and screen one batch: results, verdicts, plant name and plant hash."""
    plant = _plant(job.plant_ref)
    results = simulate_trials(plant, list(job.specs))
    config = _criteria(job.criteria_path, job.plant_ref)
    return results, [screen(r, config) for r in results], plant.name, plant.parameter_hash()


def run_batch(job: _Job) -> tuple[list, int]:
    """Simulate, screen and encode one batch; runs in a worker process.

    Returns
    -------
    rows : list
        What the store's ``trials.prepare_batch`` made of the batch (picklable rows for its
        ``trials.add_prepared``).
    failed : int
        Trials of the batch whose simulation failed.
    """
    results, verdicts, name, phash = simulate_batch(job)
    return job.prepare(results, verdicts, name, phash), sum(not r.ok for r in results)


@contextmanager
def new_campaign(sink, name: str, settings: dict, plant_name: str | None,
                 plant_hash: str | None) -> Iterator[int]:
    """The campaign's id for the block; a campaign this call created is deleted again when
    the block fails (or is interrupted) before any trial of it was stored, so that a plant
    failing at once leaves no empty campaign behind. A campaign that existed is kept."""
    known = {c["id"] for c in sink.campaigns.list()}
    campaign = sink.campaigns.create(name, settings, plant_name, plant_hash)
    try:
        yield campaign
    except BaseException:
        if campaign not in known:
            sink.campaigns.discard_empty(campaign)
        raise


def pending_specs(specs: Sequence[TrialSpec], sink: SweepStore, plant_hash: str
                  ) -> tuple[list[TrialSpec], int]:
    """The specs whose keys are not stored yet, and how many were skipped."""
    keys = [s.key(plant_hash) for s in specs]
    known = sink.trials.existing_keys(keys)
    todo = [s for s, k in zip(specs, keys, strict=True) if k not in known]
    return todo, len(specs) - len(todo)


def _batches(specs: Sequence[TrialSpec], size: int) -> Iterator[tuple[TrialSpec, ...]]:
    for i in range(0, len(specs), size):
        yield tuple(specs[i:i + size])


def run_sweep(specs: Sequence[TrialSpec], sink: SweepStore, *, plant_ref: str | None = None,
              criteria_path: str | None = None, campaign_id: int | None = None,
              batch_size: int = 64, workers: int = 1, scheduler: str | None = None,
              worker_timeout_s: float = DASK_WORKER_TIMEOUT_S,
              progress: Callable[[int, int], None] | None = None,
              cancelled: Callable[[], bool] | None = None) -> SweepReport:
    """Simulate, screen and store the trials of ``specs`` not stored yet.

    Parameters
    ----------
    specs : sequence of TrialSpec
    sink : SweepStore
        The store; written only from this process, one transaction per batch.
    plant_ref : str or None
        ``"module:factory"`` of the plant, ``None`` for the default plant (a reference, not
        an object, so that worker processes can build their own).
    criteria_path : str or None
        TOML criteria file, ``None`` for the paper's defaults.
    campaign_id : int or None
        Campaign the trials belong to.
    batch_size : int
        Trials per batch (and per transaction).
    workers : int
        Local worker processes; 1 runs batches in this process.
    scheduler : str or None
        Address of a Dask distributed scheduler; overrides ``workers``.
    worker_timeout_s : float
        With ``scheduler``: how long to wait for a live Dask worker before giving up [s]
        (:class:`LimError` naming the scheduler, before any batch is sent).
    progress : callable(done, total), optional
        Called after each stored batch with the trials done so far (skipped ones included).
    cancelled : callable() -> bool, optional
        Polled between batches; when it returns true the sweep stops after storing the
        batches already finished.

    Returns
    -------
    SweepReport
    """
    if batch_size < 1:
        raise BadInput(f"must be at least 1, got {batch_size!r}", param="batch_size",
                       value=batch_size)
    if workers < 1:
        raise BadInput(f"must be at least 1, got {workers!r}", param="workers", value=workers)
    _check_timeout(worker_timeout_s)
    t0 = time.perf_counter()
    plant = _plant(plant_ref)
    info = plant.info()
    for channel in {s.channel for s in specs}:
        info.check_channel(channel)
    _criteria(criteria_path, plant_ref)  # fail early on a bad criteria file, before any work
    sink.plants.register(info, plant_ref or "default")
    todo, skipped = pending_specs(specs, sink, plant.parameter_hash())
    report = SweepReport(skipped=skipped)
    total = len(specs)
    done = skipped
    if progress:
        progress(done, total)
    jobs = [_Job(plant_ref, criteria_path, b, sink.trials.prepare_batch)
            for b in _batches(todo, batch_size)]
    run = _Run(workers, scheduler, worker_timeout_s, cancelled)
    for stored in _execute(jobs, sink, campaign_id, run):
        report.trial_ids.extend(stored.ids)
        report.simulated += stored.trials
        report.failed += stored.failed
        done += stored.trials
        if progress:
            progress(done, total)
    # The sources stop on their own once cancelled; what they stored is reported above.
    report.cancelled = report.simulated < len(todo)
    report.elapsed_s = time.perf_counter() - t0
    return report


@dataclass(frozen=True)
class _Stored:
    """One batch written to the store."""
    trials: int
    failed: int
    ids: list[int]


def _store(sink: SweepStore, batch: tuple[list, int], campaign_id: int | None) -> _Stored:
    prepared, failed = batch
    added = sink.trials.add_prepared(prepared, campaign_id)
    return _Stored(len(prepared), failed, list(added.ids))


@dataclass(frozen=True)
class _Run:
    """Where the batches run: this process, ``workers`` processes or a Dask scheduler."""
    workers: int
    scheduler: str | None
    worker_timeout_s: float
    cancelled: Callable[[], bool] | None


def _execute(jobs: list[_Job], sink: SweepStore, campaign_id: int | None, run: _Run
             ) -> Iterator[_Stored]:
    """Run the jobs in this process, a pool or on Dask; yield each batch once it is stored."""
    if not jobs:
        return
    if run.scheduler:
        source = _execute_dask(jobs, run.scheduler, run.worker_timeout_s, run.cancelled)
    elif run.workers > 1:
        source = _execute_pool(jobs, run.workers, run.cancelled)
    else:
        yield from _execute_local(jobs, sink, campaign_id, run.cancelled)
        return
    for prepared in source:
        yield _store(sink, prepared, campaign_id)


def _execute_local(jobs: list[_Job], sink: SweepStore, campaign_id: int | None,
                   cancelled: Callable[[], bool] | None) -> Iterator[_Stored]:
    """Simulate batch k+1 while a writer thread encodes and stores batch k.

    The compiled kernels release the GIL, so encoding (zlib) and SQLite writes overlap with
    the simulation; batches are still stored in order, one transaction each.
    """
    from concurrent.futures import ThreadPoolExecutor

    def write(sim) -> _Stored:
        results = sim[0]
        return _store(sink, (sink.trials.prepare_batch(*sim), sum(not r.ok for r in results)),
                      campaign_id)

    with ThreadPoolExecutor(max_workers=1, thread_name_prefix="lim-sweep-writer") as writer:
        pending = None
        for job in jobs:
            if cancelled and cancelled():
                break
            sim = simulate_batch(job)  # overlaps the write of the batch before
            if pending is not None:  # that batch is stored (or its error raised) first
                yield pending.result()
            pending = writer.submit(write, sim)
        if pending is not None:
            yield pending.result()


def watch_parent(parent_pid: int, poll_s: float = 0.5) -> None:
    """Worker initializer: exit at once when the process that started us is gone.

    A parent killed with SIGKILL cannot tell its pool to stop; orphaned workers would wait
    for work forever, each holding its memory. A daemon thread polls the parent pid.
    """
    import os
    import threading

    def watch() -> None:
        while True:
            time.sleep(poll_s)
            if os.getppid() != parent_pid:
                os._exit(1)

    threading.Thread(target=watch, name="lim-parent-watch", daemon=True).start()


def _worker_init(parent_pid: int) -> None:
    """A worker's set-up: a process group of its own, deaf to Ctrl-C, watching its parent.

    Ctrl-C reaches the terminal's whole foreground group; the parent alone handles it and
    kills its workers by their groups (:func:`_kill_workers`), so a worker never prints an
    interrupted traceback. SIGINT was blocked when the worker was started
    (:func:`_start_worker`): a Ctrl-C during its start-up is discarded here.
    """
    import os

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})
    try:
        os.setpgid(0, 0)
    except OSError:  # already a group leader (cannot happen for a spawned child)
        pass
    watch_parent(parent_pid)


def _worker_main(conn, parent_pid: int) -> None:
    """A worker process: run the jobs read from ``conn``, answer each with
    ``(True, result)`` or ``(False, exception)``, until the parent closes its end."""
    _worker_init(parent_pid)
    while True:
        try:
            job = conn.recv()
        except (EOFError, OSError):
            return
        answer: tuple[bool, Any]
        try:
            answer = (True, run_batch(job))
        except BaseException as exc:  # noqa: BLE001 - every failure goes to the parent
            answer = (False, plant_failure(exc, job.plant_ref) or exc)
        try:
            conn.send(answer)
        except Exception as exc:  # noqa: BLE001 - an exception that does not pickle
            conn.send((False, LimError(f"{type(answer[1]).__name__}: {answer[1]}; {exc}")))


@dataclass
class _Worker:
    process: Any
    conn: Any
    jobs: list = field(default_factory=list)  # sent, not answered yet, in order


def _start_worker(ctx, parent_pid: int) -> _Worker:
    """Spawn one worker with SIGINT blocked: the child inherits the mask across fork and
    exec, so a Ctrl-C during its start-up waits for its set-up, which ignores it."""
    parent_end, child_end = ctx.Pipe()
    process = ctx.Process(target=_worker_main, args=(child_end, parent_pid),
                          name="lim-sweep-worker", daemon=True)
    blocked = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    try:
        process.start()
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, blocked)
    child_end.close()  # the worker's end lives in the worker: its death is our EOF
    return _Worker(process, parent_end)


def _kill_workers(workers: list[_Worker]) -> None:
    """SIGKILL each worker's process group (the worker and whatever it started), then reap."""
    import os

    for w in workers:
        pid = w.process.pid
        try:
            os.killpg(pid, signal.SIGKILL)
        except OSError:  # not yet its own group leader, or gone
            try:
                os.kill(pid, signal.SIGKILL)
            except OSError:
                pass
    for w in workers:
        w.process.join(timeout=2.0)
        w.conn.close()


def _execute_pool(jobs: list[_Job], workers: int, cancelled: Callable[[], bool] | None
                  ) -> Iterator[Any]:
    """Run the jobs in ``workers`` spawned processes, two batches queued per worker.

    A small pool of its own rather than concurrent.futures': stopped early (Ctrl-C, SIGTERM,
    an error, the consumer gone) it kills its workers at once instead of waiting for the
    batches in flight, and no thread of it is left blocked on a half-written answer. What
    was stored stays consistent: each stored batch is one transaction. Spawn, not fork: the
    parent may hold threads (numba, the TUI) and an open database.
    """
    import multiprocessing as mp
    import os

    ctx = mp.get_context("spawn")
    queue = iter(jobs)
    pool: list[_Worker] = []
    try:
        pool.extend(_start_worker(ctx, os.getpid()) for _ in range(min(workers, len(jobs))))
        for w in pool:
            _feed(w, queue, 2)
        while any(w.jobs for w in pool):
            for w in _ready(pool):
                yield _answer(w)
                if cancelled and cancelled():
                    return
                _feed(w, queue, 1)
        for w in pool:
            w.conn.close()  # EOF: the worker returns
            w.process.join(timeout=5.0)
    finally:
        _kill_workers([w for w in pool if w.process.exitcode is None])


def _feed(worker: _Worker, queue: Iterator[_Job], n: int) -> None:
    for job in itertools.islice(queue, n):
        worker.conn.send(job)
        worker.jobs.append(job)


def _ready(pool: list[_Worker]) -> list[_Worker]:
    """The busy workers with an answer to read (or dead: their EOF is an answer too)."""
    from multiprocessing.connection import wait

    busy = {w.conn: w for w in pool if w.jobs}
    return [busy[c] for c in wait(list(busy))]


def _answer(worker: _Worker) -> Any:
    """The result of the worker's oldest job; its error raised; a dead worker a LimError."""
    try:
        ok, value = worker.conn.recv()
    except (EOFError, OSError):
        worker.process.join(timeout=2.0)
        raise LimError(f"a sweep worker process died (exit code {worker.process.exitcode}) "
                       f"running a batch of {len(worker.jobs[0].specs)} trials; the batches "
                       "stored before are kept") from None
    worker.jobs.pop(0)
    if not ok:
        raise value
    return value


def _execute_dask(jobs: list[_Job], scheduler: str, worker_timeout_s: float,
                  cancelled: Callable[[], bool] | None) -> Iterator[Any]:
    """Run the jobs on a Dask cluster; fail (:class:`LimError` naming the scheduler and what
    was stored) once no live worker has been there for ``worker_timeout_s``, at the start
    or mid-sweep: the scheduler would hold the batches for a worker forever."""
    dist = _distributed()
    client = _client(scheduler)
    try:
        _wait_for_a_worker(client, scheduler, worker_timeout_s)
        futures = client.map(run_batch, jobs, pure=False)
        sizes = {f.key: len(j.specs) for f, j in zip(futures, jobs, strict=True)}
        pending, stored, alone_since = set(futures), 0, None
        while pending:
            try:
                done, pending = dist.wait(pending, timeout=_DASK_POLL_S,
                                          return_when="FIRST_COMPLETED")
            except TimeoutError:  # nothing finished: are there still workers?
                alone_since = _check_workers(client, scheduler, worker_timeout_s, alone_since,
                                             stored)
                continue
            alone_since = None
            for fut in done:
                try:
                    value = fut.result(timeout=_DASK_POLL_S)
                except TimeoutError:  # its result was lost with its worker: computed again
                    pending.add(fut)
                    continue
                yield value
                stored += sizes[fut.key]
            if cancelled and cancelled():
                client.cancel(list(pending))
                return
    finally:
        client.close()


#: How often a sweep on Dask looks for live workers while no batch finishes [s].
_DASK_POLL_S = 0.5


def _check_workers(client, scheduler: str, timeout_s: float, alone_since: float | None,
                   stored: int) -> float | None:
    """When the cluster has had no worker since ``alone_since`` for ``timeout_s``, raise;
    else the time it has been without one (None: it has workers)."""
    if client.nthreads():
        return None
    now = time.monotonic()
    if alone_since is None:
        return now
    if now - alone_since >= timeout_s:
        raise LimError(f"scheduler {scheduler}: no live Dask worker for {timeout_s:g} s "
                       f"mid-sweep; {stored} trials stored (a rerun completes the sweep)")
    return alone_since


def _distributed():
    """The ``distributed`` package (lazy: Dask costs a second of import, and only a sweep on
    a cluster needs it)."""
    try:
        import distributed
    except ImportError as exc:  # declared as a dependency; guard a broken install
        raise LimError(f"scheduler: a Dask cluster needs lim's [cluster] extra "
                       f"(pip install 'ship-lim[cluster]'): {exc}") from None
    return distributed


def _client(scheduler: str):
    try:
        return _distributed().Client(scheduler, timeout=5)
    except LimError:
        raise
    except Exception as exc:
        raise BadInput(f"cannot connect to {scheduler!r}: {exc}", param="scheduler",
                       value=scheduler) from None


def _wait_for_a_worker(client, scheduler: str, timeout_s: float) -> None:
    try:
        client.wait_for_workers(1, timeout=timeout_s)
    except TimeoutError:  # dask.distributed.TimeoutError is the builtin one
        raise LimError(f"scheduler {scheduler}: no live Dask worker within {timeout_s:g} s; "
                       "nothing sent, nothing stored") from None


def _check_timeout(timeout_s: float) -> None:
    if not (isinstance(timeout_s, int | float) and timeout_s > 0 and timeout_s < float("inf")):
        raise BadInput(f"must be a finite number of seconds > 0, got {timeout_s!r}",
                       param="worker_timeout_s", value=timeout_s)


def check_scheduler(address: str, timeout_s: float = 3.0,
                    worker_timeout_s: float | None = None) -> None:
    """Refuse a Dask scheduler address nothing answers on, before any work is created.

    Parameters
    ----------
    address : str
        ``HOST:PORT``, ``tcp://HOST:PORT`` (or ``tls``, ``ws``, ``wss``), or the
        ``inproc://`` address of a scheduler running in this process.
    timeout_s : float
        How long to try to connect [s].
    worker_timeout_s : float or None
        Also wait this long for a live worker [s]; None: the address alone is checked.

    Raises
    ------
    BadInput
        The address is malformed or no connection can be made within ``timeout_s``.
    LimError
        The scheduler answers but no worker joined it within ``worker_timeout_s``.

    Examples
    --------
    >>> check_scheduler("inproc://x")
    Traceback (most recent call last):
    ...
    lim.core.base.errors.BadInput: scheduler: no Dask scheduler runs in this process at 'inproc://x'
    """
    _check_address(address, timeout_s)
    if worker_timeout_s is not None:
        _check_timeout(worker_timeout_s)
        client = _client(address)
        try:
            _wait_for_a_worker(client, address, worker_timeout_s)
        finally:
            client.close()


def _check_address(address: str, timeout_s: float) -> None:
    import socket
    from urllib.parse import urlsplit

    text = address if "://" in address else f"tcp://{address}"
    try:
        parts = urlsplit(text)
        host, port = parts.hostname, parts.port
    except ValueError:
        parts, host, port = None, None, None
    if parts is not None and parts.scheme == "inproc":
        _check_inproc(address)  # a cluster inside this process (tests, notebooks)
        return
    if parts is None or parts.scheme not in ("tcp", "tls", "ws", "wss") or not host or not port:
        raise BadInput(f"expected HOST:PORT or tcp://HOST:PORT, got {address!r}",
                       param="scheduler", value=address)
    try:
        socket.create_connection((host, port), timeout=timeout_s).close()
    except OSError as exc:
        raise BadInput(f"cannot connect to {address!r}: {exc.strerror or exc}",
                       param="scheduler", value=address) from None


def _check_inproc(address: str) -> None:
    """An ``inproc://IP/PID/N`` address names a scheduler of this very process: refuse one
    no scheduler here listens on (another process's, a typo) before Dask fails to unpack it."""
    inproc = _distributed().comm.inproc
    try:
        listening = inproc.global_manager.get_listener_for(address.split("://", 1)[1])
    except ValueError:  # not IP/PID/N, or another process's
        listening = None
    if listening is None:
        raise BadInput(f"no Dask scheduler runs in this process at {address!r}",
                       param="scheduler", value=address)


def acceptance_map(rows: Iterable[dict]) -> list[CellSummary]:
    """Acceptance per (channel, std, period) cell from trial rows.

    Parameters
    ----------
    rows : iterable of dict
        Trial rows with ``channel``, ``std``, ``period_s`` and ``passed`` (as listed by the
        store); rows of measured trials without std/period are ignored.

    Returns
    -------
    list of CellSummary, sorted by channel, std, period.
    """
    cells: dict[tuple, CellSummary] = {}
    for r in rows:
        if r.get("std") is None or r.get("period_s") is None:
            continue
        key = (r["channel"], float(r["std"]), float(r["period_s"]))
        cell = cells.setdefault(key, CellSummary(*key))
        cell.trials += 1
        cell.accepted += bool(r.get("passed"))
    return [cells[k] for k in sorted(cells)]
