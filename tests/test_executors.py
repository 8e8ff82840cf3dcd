"""The frame decode pool of ``vo_eval.app.executors``: order kept, memory bounded, a bad
frame's error at its place, and no thread left behind however the consumer stops."""

from __future__ import annotations

import contextlib
import functools
import json
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from conftest import cut_sample

from vo_eval.app.executors import (
    DecodeTiming,
    InBackground,
    decode_in_order,
    decoded_frames,
    detecting,
)
from vo_eval.config import InputConfig, load_config
from vo_eval.errors import InputError
from vo_eval.io.tum import TumSource


def _decode_threads() -> list[threading.Thread]:
    return [t for t in threading.enumerate() if t.name.startswith(("vo-eval-decode",
                                                                   "vo-eval-prefetch"))]


def _no_threads_left() -> bool:
    deadline = time.monotonic() + 5.0
    while _decode_threads() and time.monotonic() < deadline:
        time.sleep(0.01)
    return not _decode_threads()


def test_results_come_in_loader_order_whatever_order_they_finish_in() -> None:
    rng = np.random.default_rng(4)
    delays = rng.uniform(0.0, 0.01, 40)

    def loader(i: int) -> Callable[[], int]:
        def load() -> int:
            time.sleep(float(delays[i]))  # later frames often finish first
            return i
        return load

    assert list(decode_in_order((loader(i) for i in range(40)), 3, 6)) == list(range(40))
    assert _no_threads_left()


@pytest.mark.parametrize("in_flight", [1, 3])
def test_at_most_in_flight_frames_are_decoded_ahead_of_the_consumer(in_flight: int) -> None:
    """A counting fake decoder: when a loader starts, the frames started that the (slow)
    consumer has not finished with never exceed ``in_flight``, and do reach it."""
    lock = threading.Lock()
    started, taken, ahead = [0], [0], []

    def load() -> int:
        with lock:
            started[0] += 1
            ahead.append(started[0] - taken[0])
        return 0

    for _ in decode_in_order((load for _ in range(30)), 4, in_flight):
        time.sleep(0.005)
        with lock:
            taken[0] += 1
    assert started[0] == 30
    assert max(ahead) == in_flight


def test_the_error_of_frame_k_comes_after_frames_before_it_and_stops_the_threads() -> None:
    ran: list[int] = []

    def loader(i: int) -> Callable[[], int]:
        def load() -> int:
            ran.append(i)
            if i == 5:
                raise InputError(f"frame{i}.png: corrupt")
            return i
        return load

    got: list[int] = []
    with pytest.raises(InputError, match=r"^frame5\.png: corrupt$"):
        for item in decode_in_order((loader(i) for i in range(1000)), 2, 4):
            got.append(item)
    assert got == [0, 1, 2, 3, 4]
    assert max(ran) < 5 + 4  # nothing decoded beyond the look-ahead
    assert _no_threads_left()


def test_the_readers_own_error_comes_in_order_too() -> None:
    def loaders() -> Iterator[Callable[[], int]]:
        yield lambda: 0
        yield lambda: 1
        raise InputError("log.mcap: the log changed while reading")

    got: list[int] = []
    with pytest.raises(InputError, match="changed while reading"):
        got.extend(decode_in_order(loaders(), 2, 4))
    assert got == [0, 1]


@pytest.mark.parametrize("stop", [KeyboardInterrupt, RuntimeError])
def test_a_consumer_that_stops_leaves_no_thread_and_cancels_the_rest(
    stop: type[BaseException],
) -> None:
    """Ctrl-C (or an error of the VO) at frame 3 of 10 000: the reading stops, frames
    not started are never decoded, the pool's threads are gone."""
    started = [0]

    def load() -> int:
        started[0] += 1
        time.sleep(0.001)
        return 0

    with pytest.raises(stop):
        with contextlib.closing(decode_in_order((load for _ in range(10_000)), 2, 4)) as it:
            for k, _ in enumerate(it):
                if k == 3:
                    raise stop()
    assert _no_threads_left()
    assert started[0] <= 3 + 4


def test_a_tum_folder_decodes_the_same_frames_on_the_pool(tmp_path: Path) -> None:
    trial = cut_sample(tmp_path / "t", 6)
    cfg = load_config([], dataset_dir=trial)
    timing = DecodeTiming()
    with TumSource(trial, cfg) as src:
        serial = list(src.frames())
        pooled = list(decoded_frames(src, InputConfig(decode_threads=3, prefetch_frames=2),
                                     timing))
    assert [f.stamp_ns for f in pooled] == [f.stamp_ns for f in serial]
    assert all(np.array_equal(a.bgr, b.bgr) and np.array_equal(a.depth_m, b.depth_m)
               for a, b in zip(serial, pooled, strict=True))
    assert timing.frames == len(serial) and timing.decode_cpu_s > 0.0


def test_a_corrupt_png_at_frame_k_is_one_line_naming_it_exit_2_no_hang(tmp_path: Path) -> None:
    trial = cut_sample(tmp_path / "t", 8)
    depth = sorted((trial / "depth").iterdir())[5]
    data = bytearray(depth.read_bytes())
    data[len(data) // 2] ^= 0xFF  # a flipped byte: the chunk's CRC no longer matches
    depth.write_bytes(bytes(data))
    done = subprocess.run(
        [str(Path(sys.executable).with_name("vo-eval")), "run", str(trial), "--out",
         str(tmp_path / "R"), "--no-figures"],
        capture_output=True, text=True, timeout=120,
    )
    assert done.returncode == 2
    assert done.stderr.count("\n") == 1 and "Traceback" not in done.stderr
    assert str(depth) in done.stderr
    assert not (tmp_path / "R").exists()


def test_run_json_has_the_timing_of_every_stage_and_summary_json_does_not(
    tmp_path: Path,
) -> None:
    from vo_eval.app.run import run

    trial = cut_sample(tmp_path / "t", 6)
    out = run([trial], tmp_path / "R", figures=False, argv=["test"])
    timing = json.loads((tmp_path / "R" / "run.json").read_text())["timing_s"]
    assert set(timing["trials"]["t"]) == {
        "open", "prepare", "decode_cpu", "decode_wait", "vo", "vo_cpu", "evaluation"
    }
    assert all(v >= 0.0 for v in timing["trials"]["t"].values())
    assert timing["trials"]["t"]["decode_cpu"] > 0.0
    assert 0.0 < timing["trials"]["t"]["vo_cpu"]
    assert {"plan", "trials", "writing", "total"} <= set(timing["run"])
    assert "figures" not in timing["run"]  # --no-figures
    assert timing["run"] == out.timing_s
    assert "timing_s" not in (tmp_path / "R" / "summary.json").read_text()


def test_opencv_leaves_the_decode_threads_their_cores_while_frames_decode(
    tmp_path: Path,
) -> None:
    import os

    import cv2

    trial = cut_sample(tmp_path / "t", 3)
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    assert cores
    before = cv2.getNumThreads()
    during = []
    with TumSource(trial, load_config([], dataset_dir=trial)) as src:
        for _ in decoded_frames(src, InputConfig(decode_threads=1)):
            during.append(cv2.getNumThreads())
    assert during and set(during) == {max(1, cores - 1)}
    assert cv2.getNumThreads() == before


def test_in_background_hands_back_the_value_computed_on_its_thread() -> None:
    main = threading.get_ident()
    call = InBackground(lambda: threading.get_ident(), "vo-eval-test")
    assert call.result() != main


def test_in_background_raises_its_failure_in_the_caller() -> None:
    def fails() -> None:
        raise ImportError("no module named 'matplotlib'")

    call = InBackground(fails, "vo-eval-test")
    with pytest.raises(ImportError, match="matplotlib"):
        call.result()


def test_a_failing_plotting_warm_up_fails_the_trial_not_silently(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    from vo_eval.app import run as app_run
    from vo_eval.report import figures

    def broken() -> None:
        raise RuntimeError("font cache unreadable")

    monkeypatch.setattr(figures, "warm_up", broken)
    monkeypatch.setattr(app_run, "run_trial", lambda spec, progress=None, decoding=None: spec)
    spec = app_run.TrialSpec("t", Path("t"), load_config([]))
    with pytest.raises(RuntimeError, match="font cache unreadable"):
        app_run.run_and_draw(spec, figures=True)
    # Without figures nothing is imported or warmed up, so nothing can fail.
    assert app_run.run_and_draw(spec, figures=False).result is spec


def test_the_pool_detects_each_frames_features_where_it_decodes_it(tmp_path: Path) -> None:
    trial = cut_sample(tmp_path / "t", 4)
    cfg = load_config([], dataset_dir=trial)
    with TumSource(trial, cfg) as src:
        frames = list(decoded_frames(src, InputConfig(decode_threads=2, prefetch_frames=2),
                                     then=detecting(cfg.features, True)))
    assert len(frames) >= 3  # the colour frames that have a depth frame
    for f in frames:
        assert f.detection is not None and f.detection.made_with == (cfg.features, True)
        assert f.detection.n_detected > 20


def test_only_a_trial_run_in_the_writing_process_imports_the_writing_modules() -> None:
    """A trial run by the run's own process imports pandas beside its VO
    (app.run.WRITING_MODULES); a worker process, which writes nothing, does not."""
    from vo_eval.app import run as app_run
    from vo_eval.app.executors import make_executor

    spec = app_run.TrialSpec("t", Path("t"), load_config([]))
    here, _ = app_run._trial_call(make_executor(1), [spec], None, False)
    workers, _ = app_run._trial_call(make_executor(2), [spec], None, False)
    assert isinstance(here, functools.partial) and isinstance(workers, functools.partial)
    assert here.keywords["writing"] is True
    assert workers.keywords.get("writing", False) is False


def test_a_failed_import_for_the_writing_is_not_blamed_on_the_trial(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """Without figures a trial run in the writing process does not wait for its
    background import of the tables' modules: a failure there is the writing's own
    import to raise (as before the import moved beside the VO), not the trial's."""
    from vo_eval.app import run as app_run

    def broken(figures: bool, writing: bool = False) -> None:
        raise ImportError("pandas is broken here")

    def trial(spec: object, progress: object = None, decoding: Any = None) -> object:
        decoding()  # the imports start as the frames decode
        return spec

    monkeypatch.setattr(app_run, "_later_imports", broken)
    monkeypatch.setattr(app_run, "run_trial", trial)
    spec = app_run.TrialSpec("t", Path("t"), load_config([]))
    assert app_run.run_and_draw(spec, figures=False, writing=True).result is spec
    with pytest.raises(ImportError, match="pandas is broken here"):  # figures need them
        app_run.run_and_draw(spec, figures=True, writing=True)


def test_every_trial_failing_is_reported_before_a_failed_import_beside_the_workers(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """With worker processes, when every trial failed the run says so (one line, its
    input's error), not that an import beside the workers failed."""
    from vo_eval.app import run as app_run

    trials = []
    for name in ("a", "b"):
        trial = cut_sample(tmp_path / name, 3)
        first = sorted((trial / "rgb").iterdir())[0]
        first.write_bytes(first.read_bytes()[:100])  # a cut PNG
        trials.append(trial)

    def broken(figures: bool) -> None:
        raise ImportError("pandas is broken here")

    monkeypatch.setattr(app_run, "_imports_for_results", broken)
    with pytest.raises(InputError, match=r"every trial failed; first: a: .*a/rgb/"):
        app_run.run(trials, tmp_path / "out", jobs=2, figures=False, argv=["test"])
    assert not (tmp_path / "out").exists()
