"""`vo-eval run` on several trials: worker processes and a dask cluster give the same
results as one process, and one broken trial does not stop the others."""

from __future__ import annotations

import threading
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest
from click.testing import CliRunner
from conftest import cut_sample
from vo_eval.cli import main

BROKEN_PNG = "1305031102.226738.png"  # the 4th depth image of the sample


def invoke(*args: str | Path) -> tuple[int, str, str]:
    """Run the CLI in this process; a non-exit exception is re-raised."""
    result = CliRunner().invoke(main, [str(a) for a in args])
    if result.exception and not isinstance(result.exception, SystemExit):
        raise result.exception
    return result.exit_code, result.stdout, result.stderr


@pytest.fixture(scope="module")
def manifest(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Three short trials (the middle one with a truncated depth PNG) in a manifest."""
    root = tmp_path_factory.mktemp("trials")
    cut_sample(root / "data" / "first", 8)
    broken = cut_sample(root / "data" / "broken", 8)
    png = broken / "depth" / BROKEN_PNG
    png.write_bytes(png.read_bytes()[:100])
    cut_sample(root / "data" / "last", 10)
    path = root / "datasets.toml"
    path.write_text(
        '[[trial]]\npath = "data/first"\n\n'
        '[[trial]]\npath = "data/broken"\nname = "corrupt"\n\n'
        '[[trial]]\npath = "data/last"\nprior = "zero"\n'
    )
    return path


@pytest.fixture(scope="module")
def cluster() -> Iterator[str]:
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(
        n_workers=2, processes=True, threads_per_worker=1, host="127.0.0.1",
        dashboard_address=None,
    ) as lc:
        yield lc.scheduler_address


def _tree(out: Path) -> dict[str, bytes]:
    return {
        str(p.relative_to(out)): p.read_bytes()
        for p in sorted((out / "trials").rglob("*")) if p.is_file()
    } | {"summary.csv": (out / "summary.csv").read_bytes()}


def test_every_executor_gives_the_same_results_and_reports_the_broken_trial(
    manifest: Path, cluster: str, tmp_path: Path
) -> None:
    trees = {}
    for how, extra in {
        "jobs1": ["--jobs", "1"],
        "jobs2": ["--jobs", "2"],
        "dask": ["--dask-scheduler", cluster],
    }.items():
        out = tmp_path / how
        code, _, stderr = invoke("run", manifest, "--out", out, "--no-figures", *extra)
        assert code == 2, (how, stderr)
        assert f"vo-eval: error: trial corrupt: {manifest.parent / 'data' / 'broken'}" in stderr
        assert BROKEN_PNG in stderr and "Traceback" not in stderr
        trees[how] = _tree(out)
    assert trees["jobs2"] == trees["jobs1"]
    assert trees["dask"] == trees["jobs1"]
    summary = trees["jobs1"]["summary.csv"].decode()
    lines = summary.splitlines()[1:]
    assert [ln.split(",")[:2] for ln in lines] == [
        ["first", "unweighted"], ["first", "error_weighted"], ["first", "inverse_variance"],
        ["corrupt", "failed"],
        ["last", "unweighted"], ["last", "error_weighted"], ["last", "inverse_variance"],
    ]
    assert "error:" in lines[3] and BROKEN_PNG in lines[3]
    assert all(",zero," in ln for ln in lines[4:])  # the manifest's prior
    assert not any(k.startswith("corrupt/") for k in trees["jobs1"])


def test_unreachable_scheduler_is_one_line(
    manifest: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    pytest.importorskip("distributed")
    monkeypatch.setattr("vo_eval.app.executors.DASK_CONNECT_TIMEOUT_S", 1.0)
    code, _, stderr = invoke(
        "run", manifest, "--out", tmp_path / "o", "--dask-scheduler", "tcp://127.0.0.1:9"
    )
    assert code == 2
    assert stderr.startswith("vo-eval: error: --dask-scheduler 'tcp://127.0.0.1:9': cannot connect")
    assert not (tmp_path / "o").exists()


def test_missing_dask_extra_is_a_clear_error(
    manifest: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import sys

    monkeypatch.setitem(sys.modules, "distributed", None)  # makes the import fail
    code, _, stderr = invoke("run", manifest, "--out", tmp_path / "o", "--dask-scheduler", "tcp://x:1")
    assert code == 2 and "needs the dask extra" in stderr and "pip install" in stderr


def test_a_bug_in_one_trial_keeps_the_others_and_shows_its_traceback(
    manifest: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import vo_eval.app.run as app_run

    real = app_run.evaluate_trial

    def buggy(name: str, *args: object, **kwargs: object) -> object:
        if name == "first":
            raise ZeroDivisionError("injected")
        return real(name, *args, **kwargs)  # type: ignore[arg-type]

    monkeypatch.setattr(app_run, "evaluate_trial", buggy)
    out = tmp_path / "o"
    code, _, stderr = invoke("run", manifest, "--out", out, "--no-figures")
    assert code == 2
    assert "vo-eval: trial first hit a bug:" in stderr and "Traceback" in stderr
    assert "ZeroDivisionError: injected" in stderr
    rows = [ln.split(",")[:2] for ln in (out / "summary.csv").read_text().splitlines()[1:]]
    assert rows[0] == ["first", "failed"] and rows[1] == ["corrupt", "failed"]
    assert [r[0] for r in rows[2:]] == ["last"] * 3


class _ThreadRecordingSource:
    """A frame source stand-in whose loaders return the name of the thread that ran them."""

    def frame_loaders(self) -> Iterator[Callable[[], str]]:
        return (threading.current_thread for _ in range(6))


def _thread_state(_: int) -> tuple[int, set[str]]:
    import cv2

    from vo_eval.app.executors import decoded_frames
    from vo_eval.config import InputConfig

    loaders = decoded_frames(_ThreadRecordingSource(), InputConfig())  # type: ignore[arg-type]
    return cv2.getNumThreads(), {t.name for t in loaders}  # type: ignore[attr-defined]


def test_worker_processes_run_single_threaded() -> None:
    """With a worker per core, decode threads and OpenCV's thread pool only contend with
    the other workers: each worker decodes in its VO thread, OpenCV on one thread. This
    process (``--jobs 1``) keeps both: its frames decode on the pool's threads."""
    from vo_eval.app.executors import ProcessExecutor

    with ProcessExecutor[int, tuple[int, set[str]]](2) as pool:
        states = dict(pool.imap(_thread_state, [0, 1]))
    assert states == {0: (1, {"MainThread"}), 1: (1, {"MainThread"})}
    _, names = _thread_state(0)
    assert names and all(n.startswith("vo-eval-decode") for n in names)


def test_the_run_imports_what_it_writes_with_while_its_workers_run(
    manifest: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """With worker processes this process imports the tables' and the figures'
    libraries beside them, on a background thread, not after the last trial; in process
    each trial does (run_and_draw's ``writing``)."""
    import time

    from conftest import SAMPLE

    from vo_eval.app import run as app_run

    calls: list[tuple[bool, str, int]] = []
    done: list[float] = []
    written: list[float] = []
    first_written = threading.Event()
    original, write_trial = app_run._imports_for_results, app_run.write_trial

    def recording(figures: bool) -> None:  # a cold import that lasts past the first trial
        calls.append((figures, threading.current_thread().name, len(written)))
        first_written.wait(timeout=120)
        original(figures)
        done.append(time.monotonic())

    def writing(*args: Any) -> None:
        written.append(time.monotonic())
        first_written.set()
        write_trial(*args)

    monkeypatch.setattr(app_run, "_imports_for_results", recording)
    monkeypatch.setattr(app_run, "write_trial", writing)
    out = app_run.run([manifest], tmp_path / "many", jobs=2, figures=True, argv=["test"])
    assert out.executor == "2 worker processes"
    # begun before any trial was written, and the results were collected meanwhile
    assert calls == [(True, "vo-eval-imports", 0)]
    assert written and written[0] < done[0]
    assert (tmp_path / "many" / "figures" / "percent_errors.png").is_file()
    app_run.run([SAMPLE], tmp_path / "one", jobs=1, figures=False, argv=["test"])
    assert len(calls) == 1


def test_no_more_workers_than_trials(manifest: Path, tmp_path: Path) -> None:
    """--jobs 8 on three trials starts three workers; on one trial it runs in this
    process (which keeps its decode thread, faster than one single-threaded worker)."""
    from conftest import SAMPLE

    from vo_eval.app.run import run

    many = run([manifest], tmp_path / "many", jobs=8, figures=False, argv=["test"])
    assert many.executor == "3 worker processes"
    one = run([SAMPLE], tmp_path / "one", jobs=8, figures=False, argv=["test"])
    assert one.executor == "in process"
