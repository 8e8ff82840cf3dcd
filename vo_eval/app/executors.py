"""Where trials run: in this process, in worker processes, or on a dask.distributed cluster.

Every executor runs the same top-level function on the same (picklable) trial specs
and hands back ``(index, outcome)`` pairs as trials finish; the caller orders them by
index, so the results do not depend on the executor. A trial's failure is an
outcome (:class:`TrialFailure`), never an exception that stops the other trials.
"""

from __future__ import annotations

import dataclasses
import functools
import importlib
import itertools
import os
import queue
import signal
import sys
import threading
import time
import traceback
import uuid
from collections.abc import Callable, Generator, Iterator, Sequence
from concurrent.futures import Future, ProcessPoolExecutor, ThreadPoolExecutor, as_completed
from dataclasses import dataclass
from multiprocessing import get_context
from types import TracebackType
from typing import Any, Generic, TypeVar, cast

import cv2

from vo_eval import __version__
from vo_eval.config import FeatureConfig, InputConfig
from vo_eval.errors import VoEvalError
from vo_eval.frames import FrameSource, RGBDFrame
from vo_eval.vo.features import detect_frame

T = TypeVar("T")
R = TypeVar("R")

DASK_CONNECT_TIMEOUT_S = 20.0


class ExecutorError(VoEvalError):
    """A worker pool or cluster that cannot be used (missing extra, unreachable scheduler)."""


@dataclass(frozen=True)
class TrialFailure:
    """A trial that produced no result.

    Attributes:
        message: one line; a :class:`VoEvalError`'s message, or for anything else
            (a bug, a dead worker) the exception type and message.
        traceback: the formatted traceback of an unexpected exception, else None.
    """

    message: str
    traceback: str | None = None


def one_line(exc: BaseException) -> str:
    """An exception's message on one line."""
    return " ".join(str(exc).split())


def guarded(fn: Callable[[T], R], item: T) -> R | TrialFailure:
    """``fn(item)``, with every exception turned into a :class:`TrialFailure`.

    A bug in one trial of a long batch should not discard the others; its traceback
    travels with the failure so the CLI still shows it.
    """
    try:
        return fn(item)
    except VoEvalError as exc:
        return TrialFailure(one_line(exc))
    except Exception as exc:
        return TrialFailure(
            f"internal error (a bug): {type(exc).__name__}: {one_line(exc)}",
            traceback.format_exc(),
        )


class Executor(Generic[T, R]):
    """Base: run ``fn`` over ``items``; a context manager that stops the workers on exit."""

    description = "in process"

    def __enter__(self) -> Executor[T, R]:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        return None

    def imap(
        self, fn: Callable[[T], R], items: Sequence[T]
    ) -> Iterator[tuple[int, R | TrialFailure]]:
        """``(index, outcome)`` for each item, in the order the trials finish."""
        for i, item in enumerate(items):
            yield i, guarded(fn, item)


class SerialExecutor(Executor[T, R]):
    """One trial after the other in this process (progress bars work here)."""


# --------------------------------------------------------------------------- threads

# The libraries a trial needs that reading and decoding its frames do not, imported only
# once its decoding has started (:func:`running`), so that importing them (about a
# second, holding the GIL) overlaps the decoding (which releases it) instead of delaying
# it. FIRST: what the ground truth and the VO's first frame need, imported in the trial's
# thread straight away; LATER: the evaluation's, imported on a background thread while
# the VO runs. The worker processes' fork server imports both (ProcessExecutor).
FIRST_MODULES = ("scipy.special", "scipy.spatial", "scipy.spatial.transform")
LATER_MODULES = ("scipy.fft",)
HEAVY_MODULES = FIRST_MODULES + LATER_MODULES

_DONE = object()
_one_thread = False


def use_one_thread() -> None:
    """Run trials on one core from now on: frames decode in the VO's thread and OpenCV
    runs single-threaded. Worker processes (``--jobs N``) call this: with one worker per
    core, decode threads and OpenCV's thread pool only contend for the same cores."""
    global _one_thread
    _one_thread = True
    cv2.setNumThreads(1)


def prefetch(items: Iterator[T], depth: int = 3) -> Generator[T, None, None]:
    """Iterate ``items`` in a background thread, at most ``depth`` ahead.

    An exception raised by ``items`` is re-raised here, in order. Closing this iterator
    (or an exception in the caller) stops the thread.
    """
    slots: queue.Queue[Any] = queue.Queue(maxsize=depth)
    stop = threading.Event()

    def offer(item: Any) -> bool:
        while not stop.is_set():
            try:
                slots.put(item, timeout=0.1)
                return True
            except queue.Full:
                continue
        return False

    def produce() -> None:
        try:
            for item in items:
                if not offer(item):
                    return
            offer(_DONE)
        except BaseException as exc:  # handed to the consumer, who re-raises it
            offer(exc)

    worker = threading.Thread(target=produce, name="vo-eval-prefetch", daemon=True)
    worker.start()
    try:
        while True:
            item = slots.get()
            if item is _DONE:
                return
            if isinstance(item, BaseException):
                raise item
            yield item
    finally:
        stop.set()
        worker.join(timeout=5.0)


class InBackground(Generic[R]):
    """``fn()`` started now on a daemon thread; :meth:`result` waits for it and returns its
    value or raises its exception, so a failure there is the caller's, never lost.

    For GIL-bound work that can overlap the trial's decoding and VO (which release the
    GIL in OpenCV), e.g. importing and warming up the plotting library the trial's figures
    need afterwards.
    """

    def __init__(self, fn: Callable[[], R], name: str) -> None:
        self._value: R | None = None
        self._error: BaseException | None = None
        self._thread = threading.Thread(target=self._call, args=(fn,), name=name, daemon=True)
        self._thread.start()

    def _call(self, fn: Callable[[], R]) -> None:
        try:
            self._value = fn()
        except BaseException as exc:  # re-raised by result(), in the caller's thread
            self._error = exc

    def result(self) -> R:
        """Wait for ``fn`` and return its value (raise its exception)."""
        self._thread.join()
        if self._error is not None:
            raise self._error
        return cast(R, self._value)


@dataclass
class DecodeTiming:
    """Where the frames of a trial spent their time (``run.json`` ``timing_s``).

    Attributes:
        decode_cpu_s: CPU time of the frame loaders (reading and decoding the images),
            summed over the threads that ran them, s.
        wait_s: wall time the VO spent waiting for its next frame, s: the decoding that
            did not overlap the VO (with one thread, all of it plus the reading).
        frames: frames handed over.
    """

    decode_cpu_s: float = 0.0
    wait_s: float = 0.0
    frames: int = 0


def _timed(load: Callable[[], T]) -> tuple[T, float]:
    start = time.thread_time()
    value = load()
    return value, time.thread_time() - start


def decode_in_order(
    loaders: Iterator[Callable[[], T]],
    threads: int,
    in_flight: int,
    timing: DecodeTiming | None = None,
) -> Generator[T, None, None]:
    """Call every loader on a pool of ``threads`` threads; the results in loader order.

    PNG/JPEG decoding (OpenCV, zlib) releases the GIL, so frames decode on the other
    cores while the caller runs the VO. ``loaders`` itself is iterated in one background
    thread, in order (a log's container is read sequentially). At most ``in_flight``
    frames are decoded or being decoded that the caller has not finished with (it has
    when it asks for the next one), which bounds the memory to as many frames. A
    loader's exception is raised here at its place in the sequence, after the items
    before it. Closing this iterator (the caller's error, Ctrl-C) stops the reading,
    cancels the loaders not started and waits for those running (one frame each), so no
    thread outlives it.
    """
    free = threading.Semaphore(in_flight)
    stop = threading.Event()

    with ThreadPoolExecutor(max_workers=threads, thread_name_prefix="vo-eval-decode") as pool:

        def submitted() -> Iterator[Future[tuple[T, float]]]:
            for load in loaders:
                while not free.acquire(timeout=0.1):
                    if stop.is_set():
                        return
                yield pool.submit(_timed, load)

        futures = prefetch(submitted(), depth=in_flight)  # never full: `free` bounds it
        try:
            for k in itertools.count():
                if k:
                    free.release()  # the caller is done with the frame it had
                start = time.perf_counter()
                fut = next(futures, None)
                if fut is None:
                    return
                item, cpu_s = fut.result()
                if timing is not None:
                    timing.wait_s += time.perf_counter() - start
                    timing.decode_cpu_s += cpu_s
                    timing.frames += 1
                yield item
        finally:
            stop.set()
            futures.close()
            pool.shutdown(wait=True, cancel_futures=True)


def _in_turn(
    loaders: Iterator[Callable[[], T]], timing: DecodeTiming | None
) -> Generator[T, None, None]:
    for load in loaders:
        start = time.perf_counter()
        item, cpu_s = _timed(load)
        if timing is not None:
            timing.wait_s += time.perf_counter() - start
            timing.decode_cpu_s += cpu_s
            timing.frames += 1
        yield item


def detecting(cfg: FeatureConfig, tracked: bool) -> Callable[[RGBDFrame], RGBDFrame]:
    """``frame`` → the frame with its :class:`~vo_eval.vo.features.Detection` attached: the
    per-frame half of the VO's feature extraction, for the threads that decode the frames
    (:func:`decoded_frames`); the VO uses it as it would have computed it."""

    def attach(frame: RGBDFrame) -> RGBDFrame:
        found = detect_frame(frame.bgr, frame.depth_m, cfg, tracked)
        return dataclasses.replace(frame, detection=found)

    return attach


def _load_then(load: Callable[[], RGBDFrame], then: Callable[[RGBDFrame], RGBDFrame]) -> RGBDFrame:
    return then(load())


def decoded_frames(
    source: FrameSource,
    cfg: InputConfig,
    timing: DecodeTiming | None = None,
    then: Callable[[RGBDFrame], RGBDFrame] | None = None,
) -> Generator[RGBDFrame, None, None]:
    """``source``'s frames in order, decoded by ``cfg.decode_threads`` threads at most
    ``cfg.prefetch_frames`` ahead (:func:`decode_in_order`; meanwhile OpenCV uses the
    cores they leave), or one after the other in the caller's thread when this process
    runs single-threaded (:func:`use_one_thread`); ``then`` (e.g. :func:`detecting`) is
    applied to each frame where it was decoded, and its time counts as decoding."""
    loaders: Iterator[Callable[[], RGBDFrame]] = source.frame_loaders()
    if then is not None:
        loaders = (functools.partial(_load_then, load, then) for load in loaders)
    if _one_thread:
        return _in_turn(loaders, timing)
    frames = decode_in_order(loaders, cfg.decode_threads, cfg.prefetch_frames, timing)
    return _sharing_cores(frames, cfg.decode_threads)


def running(frames: Generator[T, None, None]) -> Iterator[T]:
    """``frames`` with its first item already asked for, so that a pool behind it
    (:func:`decode_in_order`) is decoding from now on, not from when the caller first
    reads; the caller still closes ``frames`` itself."""
    first = next(frames, _DONE)
    return frames if first is _DONE else itertools.chain([cast(T, first)], frames)


# How often the GIL changes hands while frames decode on other threads (Python's default
# is 5 ms). A decode thread returning from OpenCV, a file read or a whole-image numpy
# operation, which released the GIL, waits up to this long for it whenever a busy thread
# (the VO, an import) holds it, many times a frame: at 5 ms the pool decoded about three
# times slower beside a pure-Python thread. The whole trial shows no difference beyond
# run-to-run noise (python benchmarks/gil_convoy.py).
DECODE_SWITCH_INTERVAL_S = 0.0005


def _sharing_cores(
    frames: Generator[RGBDFrame, None, None], decode_threads: int
) -> Generator[RGBDFrame, None, None]:
    """``frames``, while they are iterated with OpenCV's thread pool shrunk to the cores
    the decode threads leave (on 2 cores, 1: the VO's parallel loops would otherwise
    wait for stripes queued behind the decoding, on a core it holds) and the GIL handed
    over every ``DECODE_SWITCH_INTERVAL_S``."""
    before = cv2.getNumThreads(), sys.getswitchinterval()
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    cv2.setNumThreads(max(1, (cores or 1) - decode_threads))
    sys.setswitchinterval(min(before[1], DECODE_SWITCH_INTERVAL_S))
    try:
        yield from frames
    finally:
        frames.close()
        cv2.setNumThreads(before[0])
        sys.setswitchinterval(before[1])


# --------------------------------------------------------------------------- processes


def _watch_parent(parent: int) -> None:
    # The fork server, not the run, is our parent process: poll the run's pid.
    while True:
        try:
            os.kill(parent, 0)
        except ProcessLookupError:
            os._exit(1)  # the run was killed (even with SIGKILL): do not finish its trials
        except PermissionError:
            pass
        time.sleep(0.5)


def _worker_init(parent: int) -> None:
    # Ctrl-C reaches the whole process group: let the parent decide and stop us.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    # One worker per core: threads inside a worker would only contend with the others.
    use_one_thread()
    threading.Thread(target=_watch_parent, args=(parent,), daemon=True).start()


class ProcessExecutor(Executor[T, R]):
    """``jobs`` worker processes on this machine.

    Forked from a fork server that has imported vo-eval once (a cold import costs
    seconds) and holds no threads or locks of the caller, unlike a plain fork.
    """

    def __init__(self, jobs: int) -> None:
        self.jobs = jobs
        self.description = f"{jobs} worker processes"
        self._pool: ProcessPoolExecutor | None = None

    def __enter__(self) -> ProcessExecutor[T, R]:
        ctx = get_context("forkserver")
        ctx.set_forkserver_preload(["vo_eval.app.run", *HEAVY_MODULES])
        self._pool = ProcessPoolExecutor(
            max_workers=self.jobs,
            mp_context=ctx,
            initializer=_worker_init,
            initargs=(os.getpid(),),
        )
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        pool, self._pool = self._pool, None
        if pool is None:
            return
        if exc_type is not None:
            # Interrupted (SIGTERM, Ctrl-C, a write error): stop the running trials now
            # instead of waiting for them. Python 3.11 has no public terminate_workers().
            for proc in list(getattr(pool, "_processes", {}).values()):
                proc.terminate()
            pool.shutdown(wait=False, cancel_futures=True)
        else:
            pool.shutdown(wait=True)

    def imap(
        self, fn: Callable[[T], R], items: Sequence[T]
    ) -> Iterator[tuple[int, R | TrialFailure]]:
        if self._pool is None:
            raise RuntimeError("ProcessExecutor used outside its with block")
        futures: dict[Future[R | TrialFailure], int] = {
            self._pool.submit(guarded, fn, item): i for i, item in enumerate(items)
        }
        for fut in as_completed(futures):
            try:
                outcome = fut.result()
            except Exception as exc:  # BrokenProcessPool: a worker died (OOM, a crash)
                outcome = TrialFailure(
                    f"worker process failed: {type(exc).__name__}: {one_line(exc)}"
                )
            yield futures[fut], outcome


def _worker_version() -> str:
    return __version__


class DaskExecutor(Executor[T, R]):
    """Trials as tasks on a ``dask.distributed`` cluster.

    The workers need the same vo-eval installed and the trial files at the same
    (absolute) paths, e.g. on a shared file system.
    """

    def __init__(self, address: str) -> None:
        self.address = address
        self.description = f"dask.distributed at {address}"
        self._client: Any = None
        self._futures: list[Any] = []

    def __enter__(self) -> DaskExecutor[T, R]:
        try:
            import distributed
        except ImportError as exc:
            raise ExecutorError(
                f"--dask-scheduler {self.address!r} needs the dask extra "
                f"(pip install 'vo-eval[dask]'): {exc}"
            ) from exc
        try:
            dist: Any = distributed  # untyped package
            client = dist.Client(self.address, timeout=DASK_CONNECT_TIMEOUT_S, set_as_default=False)
        except (OSError, TimeoutError, ValueError) as exc:
            raise ExecutorError(
                f"--dask-scheduler {self.address!r}: cannot connect: {one_line(exc)}"
            ) from exc
        self._client = client
        try:
            client.wait_for_workers(1, timeout=DASK_CONNECT_TIMEOUT_S)
            versions = client.run(_worker_version)
        except (OSError, TimeoutError) as exc:
            self._close()
            raise ExecutorError(
                f"--dask-scheduler {self.address!r}: no usable workers: {one_line(exc)}"
            ) from exc
        except Exception as exc:  # a worker without vo-eval cannot unpickle the function
            self._close()
            raise ExecutorError(
                f"--dask-scheduler {self.address!r}: workers cannot run vo-eval: "
                f"{type(exc).__name__}: {one_line(exc)}"
            ) from exc
        wrong = {w: v for w, v in versions.items() if v != __version__}
        if wrong:
            worker, version = sorted(wrong.items())[0]
            self._close()
            raise ExecutorError(
                f"--dask-scheduler {self.address!r}: worker {worker} runs vo-eval {version!r}, "
                f"this is {__version__!r}"
            )
        self.description = f"dask.distributed at {self.address} ({len(versions)} workers)"
        return self

    def _close(self) -> None:
        client, self._client = self._client, None
        if client is not None:
            if self._futures:
                client.cancel(self._futures)
            client.close()
        self._futures = []

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self._close()

    def imap(
        self, fn: Callable[[T], R], items: Sequence[T]
    ) -> Iterator[tuple[int, R | TrialFailure]]:
        dist: Any = importlib.import_module("distributed")
        if self._client is None:
            raise RuntimeError("DaskExecutor used outside its with block")
        run_id = uuid.uuid4().hex[:8]
        index: dict[str, int] = {}
        for i, item in enumerate(items):
            key = f"vo-eval-trial-{run_id}-{i}"
            index[key] = i
            self._futures.append(self._client.submit(guarded, fn, item, key=key, pure=False))
        for fut in dist.as_completed(self._futures, loop=self._client.loop):
            try:
                outcome = fut.result()
            except Exception as exc:  # KilledWorker, a lost connection, a cancelled task
                outcome = TrialFailure(f"dask task failed: {type(exc).__name__}: {one_line(exc)}")
            yield index[fut.key], outcome
            fut.release()


def make_executor(jobs: int = 1, dask_scheduler: str | None = None) -> Executor[Any, Any]:
    """The executor for ``--jobs`` / ``--dask-scheduler`` (the cluster wins)."""
    if dask_scheduler:
        return DaskExecutor(dask_scheduler)
    if jobs > 1:
        return ProcessExecutor(jobs)
    return SerialExecutor()
