"""Local generation: the coordinator, then every pending shard in K processes, reporting progress.

Progress goes to a callback (the command line draws it: ``services/cli/progress.py``); this module prints
nothing.
"""

from __future__ import annotations

import contextlib
import multiprocessing as mp
import os
import signal
import threading
import time
from concurrent.futures import ProcessPoolExecutor, as_completed

from shared.errors import InvalidInput
from shared.generation.coordinator import build_store, finalize_store, pending_shards
from shared.generation.planning import store_spec
from shared.generation.shard import generate_shard
from shared.generation.spec import DatasetSpec
from shared.home import apply_forwarded_env, forwarded_env
from shared.progress import Progress, report
from shared.store import schema
from shared.store.location import StoreLocation
from shared.store.verify import invalidate_damaged_shards

#: seconds between two checks of a pool worker that the generating process is still alive
WATCHDOG_PERIOD_S = 0.5
_PR_SET_PDEATHSIG = 1  # linux/prctl.h


class GenerationInterrupted(KeyboardInterrupt):
    """SIGTERM or SIGHUP reached ``generate_local``: it stops like Ctrl-C (workers stopped, no shard lost)."""

    def __init__(self, signum: int):
        super().__init__(f"interrupted by {signal.Signals(signum).name}")
        self.signum = signum


def _context():
    # fsspec/s3fs and pybullet are not fork-safe: never fork a process that may hold them
    if "forkserver" in mp.get_all_start_methods():
        ctx = mp.get_context("forkserver")
        # workers fork from a server that has already imported the generation stack (numpy, zarr, pybullet,
        # trimesh): saves about a second of start-up per worker; no connection or file is opened by imports
        ctx.set_forkserver_preload(["shared.generation.shard", "shared.rendering.pybullet_renderer",
                                    "shared.objects.catalogue", "shared.store.reader"])
        return ctx
    return mp.get_context("spawn")


def _init_worker(env: dict[str, str], owner_pid: int | None = None) -> None:
    """Pool worker start-up: the owner's settings (:func:`shared.home.forwarded_env`; forkserver children
    inherit the server's old env); exit when the generating process ``owner_pid`` dies."""
    apply_forwarded_env(env)
    exit_with_owner(owner_pid)


def exit_with_owner(owner_pid: int | None) -> None:
    """In a pool worker: exit when its parent dies (the death signal) or when ``owner_pid``, the process
    that owns the pool, dies (a watchdog thread; None: none). Used by generation and evaluation pools."""
    _die_with_parent()
    if owner_pid is not None:
        _start_watchdog(owner_pid)


def _die_with_parent() -> None:
    """Linux: SIGKILL this process when its parent (the forkserver) dies (``prctl(PR_SET_PDEATHSIG)``)."""
    import sys

    if not sys.platform.startswith("linux"):
        return
    try:
        import ctypes

        ctypes.CDLL(None, use_errno=True).prctl(_PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0)
    except (OSError, AttributeError):  # no libc prctl: the watchdog still covers it
        pass


def _proc_stat(pid: int) -> tuple[str, str] | None:
    """``(state, start time)`` of ``pid`` from ``/proc/PID/stat`` (fields 3 and 22); None when unreadable."""
    try:
        with open(f"/proc/{pid}/stat", "rb") as fh:
            fields = fh.read().rsplit(b")", 1)[1].split()
        return fields[0].decode(), fields[19].decode()
    except (OSError, IndexError):
        return None


def _owner_alive(pid: int, started: str | None) -> bool:
    """True while ``pid`` runs: not gone, not a zombie (its parent may not have reaped it yet), not reused."""
    if started is not None:  # /proc is there
        stat = _proc_stat(pid)
        return stat is not None and stat[0] not in ("Z", "X") and stat[1] == started
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        pass
    return True


def _start_watchdog(owner_pid: int) -> None:
    """A daemon thread that ends this worker within :data:`WATCHDOG_PERIOD_S` of ``owner_pid`` dying.

    Pool workers are children of the forkserver, not of the generating process, so the death signal above
    does not fire when only the generating process is killed (SIGKILL, OOM): this thread does. A shard
    being written then has no completion marker and is rewritten by the next run.
    """
    stat = _proc_stat(owner_pid)
    started = stat[1] if stat else None

    def watch() -> None:
        while _owner_alive(owner_pid, started):
            time.sleep(WATCHDOG_PERIOD_S)
        os._exit(1)

    threading.Thread(target=watch, name="depthgrasp-owner-watchdog", daemon=True).start()


@contextlib.contextmanager
def _signals_interrupt():
    """Within the block SIGTERM and SIGHUP raise :class:`GenerationInterrupted` (as SIGINT raises
    KeyboardInterrupt), so the pool is stopped by the same code; only in the main thread."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def handler(signum, _frame):
        raise GenerationInterrupted(signum)

    sigs = [signal.SIGTERM] + ([signal.SIGHUP] if hasattr(signal, "SIGHUP") else [])
    previous = {s: signal.signal(s, handler) for s in sigs}
    try:
        yield
    finally:
        for s, h in previous.items():
            signal.signal(s, h)


def _stop_pool(pool: ProcessPoolExecutor, futures) -> None:
    """Cancel queued shards and end the running workers now (the forkserver and the resource tracker then
    exit by themselves: they live while a worker holds their pipes)."""
    for fut in futures:
        fut.cancel()
    procs = list((getattr(pool, "_processes", None) or {}).values())
    pool.shutdown(wait=False, cancel_futures=True)
    for p in procs:
        with contextlib.suppress(Exception):
            p.terminate()
    deadline = time.monotonic() + 5.0
    for p in procs:
        with contextlib.suppress(Exception):
            p.join(max(0.0, deadline - time.monotonic()))
            if p.is_alive():
                p.kill()


def generate_local(spec: DatasetSpec, url: str, workers: int = 1, progress: Progress | bool | None = None,
                   overwrite: bool = False) -> dict:
    """Create (or resume) the store at ``url`` and generate every missing shard with ``workers`` processes.

    Returns ``{"url", "num_samples", "num_shards", "generated", "skipped_shards", "repaired_shards",
    "seconds", "samples_per_s", "finalized", "shard_cpu_seconds"}``; ``samples_per_s`` counts the samples
    generated by this run only, ``shard_cpu_seconds`` is the CPU time the shard tasks used (all workers
    together). A rerun first checks the digest of every complete shard and regenerates the damaged ones
    (``repaired_shards``). SIGTERM and SIGHUP stop the run like Ctrl-C (:class:`GenerationInterrupted`):
    queued shards are cancelled, pool workers ended; a pool worker also exits when this process dies.

    ``progress`` (:mod:`shared.progress`; None, or a bool as before: no reports): the ``planning`` and
    ``planned`` reports of :func:`shared.generation.coordinator.build_store`, then
    ``progress(done, num_samples, stage="samples")`` once before the first shard (``done``: samples already
    in the store), after each shard, and with one worker (shards generated in this process) after each
    sample.
    """
    if workers < 1:
        raise InvalidInput(f"workers must be >= 1, got {workers}")
    location = StoreLocation.parse(url)
    with _signals_interrupt():
        return _generate(spec, location, workers, progress, overwrite)


def repair_local(url: str, workers: int = 1, progress: Progress | None = None) -> dict:
    """Regenerate the damaged and missing shards of the generated store at ``url`` from its own spec.

    The store's ``generator`` attribute is its :class:`DatasetSpec`; :func:`generate_local` then invalidates
    every shard that fails its digest check and writes every shard without a marker (same bytes as the
    first run: generation is deterministic). Returns :func:`generate_local`'s summary.
    """
    from shared.errors import StoreError
    from shared.store.reader import SampleStore

    attrs = SampleStore(url).meta
    if not attrs.generated:
        raise StoreError(f"{url} was not made by depthgrasp generate: it cannot be regenerated")
    return generate_local(store_spec(attrs), url, workers=workers, progress=progress)


def _generate(spec: DatasetSpec, location: StoreLocation, workers: int, progress: Progress | bool | None,
              overwrite: bool) -> dict:
    reports = progress if callable(progress) else None
    attrs = build_store(spec, location, overwrite=overwrite, progress=reports)
    repaired = invalidate_damaged_shards(location)  # a rerun checks the digests of what it would skip
    n, size = attrs.num_samples, attrs.shard_size
    num_shards = schema.num_shards_for(n, size)
    pending = pending_shards(location)
    done = set(range(num_shards)) - set(pending)
    sizes = {i: (lambda b: b[1] - b[0])(schema.shard_bounds(i, size, n)) for i in pending}
    total_pending = sum(sizes.values())
    t0 = time.perf_counter()
    bar = _SampleReports(reports, n, n - total_pending)
    cpu = 0.0
    if workers == 1 or len(pending) <= 1:
        for i in pending:  # in this process: a report after every sample
            cpu += generate_shard(location, i, bar.within(sizes[i]) if reports else None).cpu_seconds
            bar.advance(sizes[i])
    else:
        with ProcessPoolExecutor(max_workers=min(workers, len(pending)), mp_context=_context(),
                                 initializer=_init_worker, initargs=(forwarded_env(), os.getpid())) as pool:
            futures = {pool.submit(generate_shard, location.url, i): i for i in pending}
            try:
                for fut in as_completed(futures):
                    cpu += fut.result().cpu_seconds
                    bar.advance(sizes[futures[fut]])
            except BaseException:  # a failed shard, Ctrl-C, SIGTERM, SIGHUP: stop the workers too
                _stop_pool(pool, futures)
                raise
    seconds = time.perf_counter() - t0
    final = finalize_store(location)
    return {
        "url": location.url,
        "num_samples": n,
        "num_shards": num_shards,
        "generated": total_pending,
        "skipped_shards": len(done),
        "repaired_shards": sorted(repaired),
        "seconds": round(seconds, 3),
        "samples_per_s": round(total_pending / seconds, 1) if seconds > 0 and total_pending else None,
        "finalized": final["finalized"],
        "shard_cpu_seconds": round(cpu, 3),
    }


class _SampleReports:
    """``samples`` reports to ``progress`` (None: nothing): the store's samples done of ``total``."""

    def __init__(self, progress: Progress | None, total: int, done: int):
        self.progress, self.total, self.done = progress, total, done
        self._send(self.done)

    def _send(self, done: int) -> None:
        report(self.progress, done, self.total, stage="samples")

    def advance(self, k: int) -> None:
        self.done += k
        self._send(self.done)

    def within(self, size: int) -> Progress:
        """A ``progress(done, count)`` for :func:`generate_shard` of a shard of ``size`` samples."""
        def shard_progress(done: int, count: int, /, **_info) -> None:
            if done < count:  # the last one is :meth:`advance`'s
                self._send(self.done + done)
        return shard_progress
