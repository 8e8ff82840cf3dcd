"""Results are all or nothing: a run killed half-way leaves no summary that looks
complete and never damages an earlier results folder."""

from __future__ import annotations

import hashlib
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from conftest import SAMPLE

from vo_eval.errors import InputError
from vo_eval.io.files import ResultsFolder

# Trials per killed run: one 55-frame trial takes about a second, so the run is still
# inside its trials 1 s after it starts building results, even on a fast machine.
COPIES = 4


def _vo_eval() -> str:
    exe = shutil.which("vo-eval") or str(Path(sys.executable).parent / "vo-eval")
    assert Path(exe).exists()
    return exe


def _earlier_result(out: Path) -> dict[str, str]:
    (out / "trials" / "old").mkdir(parents=True)
    files = {"summary.csv": "trial,method\nold,unweighted\n", "run.json": "{}\n",
             "trials/old/frames.csv": "stamp_ns\n1\n"}
    for rel, text in files.items():
        (out / rel).write_text(text)
    return files


def _partials(parent: Path, name: str) -> list[Path]:
    return [p for p in parent.iterdir() if p.name.startswith(f".{name}.")]


def _kill_mid_run(args: list[str], out: Path) -> tuple[int, list[int], str]:
    """Start ``vo-eval run``, SIGTERM it once it is building its results; the exit code,
    the pids of its worker processes and its stderr."""
    proc = subprocess.Popen([_vo_eval(), "run", *args, "--out", str(out), "--no-figures"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    partial = out.parent / f".{out.name}.partial-{proc.pid}"
    deadline = time.monotonic() + 60
    while not partial.exists():
        assert proc.poll() is None, proc.stderr.read() if proc.stderr else ""
        assert time.monotonic() < deadline, "the run never started building its results"
        time.sleep(0.05)
    time.sleep(1.0)  # now inside the trials (COPIES of the sample take seconds)
    workers: list[int] = []
    psutil = sys.modules.get("psutil")
    if psutil is not None:
        workers = [c.pid for c in psutil.Process(proc.pid).children(recursive=True)]
    assert proc.poll() is None, "the run ended before it could be interrupted"
    proc.send_signal(signal.SIGTERM)
    _, stderr = proc.communicate(timeout=30)
    return proc.returncode, workers, stderr.decode()


@pytest.mark.parametrize("jobs", [1, 2])
def test_sigterm_mid_run_keeps_the_earlier_results(tmp_path: Path, jobs: int) -> None:
    if jobs > 1:
        pytest.importorskip("psutil")
    out = tmp_path / "res"
    files = _earlier_result(out)
    inputs = [str(SAMPLE)] * COPIES
    code, workers, stderr = _kill_mid_run([*inputs, "--force", "--jobs", str(jobs)], out)
    assert code == 128 + signal.SIGTERM
    assert "vo-eval: stopped by SIGTERM; what the command was writing was removed" in stderr
    got = {str(p.relative_to(out)): p.read_text() for p in out.rglob("*") if p.is_file()}
    assert got == files
    assert not _partials(tmp_path, "res")
    if jobs > 1:
        assert workers, "no worker processes were seen"
        deadline = time.monotonic() + 10
        while any(_alive(pid) for pid in workers) and time.monotonic() < deadline:
            time.sleep(0.1)
        assert not any(_alive(pid) for pid in workers)


def _alive(pid: int) -> bool:
    import psutil

    try:
        return psutil.Process(pid).status() != psutil.STATUS_ZOMBIE
    except psutil.NoSuchProcess:
        return False


def test_sigterm_on_a_first_run_leaves_no_results_folder(tmp_path: Path) -> None:
    out = tmp_path / "res"
    code, _, _ = _kill_mid_run([str(SAMPLE)] * COPIES, out)
    assert code == 128 + signal.SIGTERM
    assert not out.exists() and not _partials(tmp_path, "res")


def test_stale_partial_folders_of_killed_runs_are_removed(tmp_path: Path) -> None:
    out = tmp_path / "res"
    dead = tmp_path / ".res.partial-999999999"  # no such pid
    (dead / "trials").mkdir(parents=True)
    replaced = tmp_path / ".res.old-999999999"
    replaced.mkdir()
    live = tmp_path / f".res.partial-{os.getppid()}"  # a live process: not ours to delete
    live.mkdir()
    with ResultsFolder(out, force=False) as dest:
        tmp = dest.tmp
        assert not dead.exists() and not replaced.exists() and live.exists() and tmp.is_dir()
        (tmp / "summary.csv").write_text("new\n")
        dest.commit()
    assert (out / "summary.csv").read_text() == "new\n" and not tmp.exists()


def test_results_displaced_by_a_killed_swap_are_restored(tmp_path: Path) -> None:
    out = tmp_path / "res"
    files = _earlier_result(tmp_path / ".res.old-999999999")  # out itself is gone
    with pytest.raises(InputError, match="pass --force"), ResultsFolder(out, force=False):
        pass
    got = {str(p.relative_to(out)): p.read_text() for p in out.rglob("*") if p.is_file()}
    assert got == files


def test_out_that_is_a_file_or_a_full_folder_is_refused(tmp_path: Path) -> None:
    (tmp_path / "file").write_text("x")
    with pytest.raises(InputError, match="exists and is not a folder"):
        ResultsFolder(tmp_path / "file", force=True).__enter__()
    _earlier_result(tmp_path / "res")
    with pytest.raises(InputError, match="pass --force"):
        ResultsFolder(tmp_path / "res", force=False).__enter__()
    assert (tmp_path / "res" / "summary.csv").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file", "res"]  # no claim left


def test_same_inputs_give_byte_identical_summaries_across_runs(tmp_path: Path) -> None:
    from test_run_parallel import cut_sample, invoke

    trial = cut_sample(tmp_path / "t", 8)
    digests = set()
    for k in range(2):
        code, _, stderr = invoke("run", trial, "--out", tmp_path / f"r{k}", "--no-figures",
                                 "--set", "matching.k_b=1.0,1.4")
        assert code == 0, stderr
        digests.add(hashlib.sha256((tmp_path / f"r{k}" / "summary.csv").read_bytes()).digest())
    assert len(digests) == 1


# --- one claim per --out ------------------------------------------------------------------


def test_two_runs_racing_for_one_out_one_wins_the_other_names_it(tmp_path: Path) -> None:
    """Two real processes started together on one --out: one writes it, the other exits 2
    at once naming the winner's pid, and nothing is left beside the folder."""
    from conftest import cut_sample

    a, b = cut_sample(tmp_path / "a", 30), cut_sample(tmp_path / "b", 30)
    out = tmp_path / "R"
    procs = {
        name: subprocess.Popen(
            [_vo_eval(), "run", *[str(trial)] * COPIES, "--out", str(out), "--no-figures"],
            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
        )
        for name, trial in (("a", a), ("b", b))
    }
    errors = {name: p.communicate(timeout=300)[1] for name, p in procs.items()}
    codes = {name: p.returncode for name, p in procs.items()}
    assert sorted(codes.values()) == [0, 2], errors
    winner = next(n for n, c in codes.items() if c == 0)
    loser = "b" if winner == "a" else "a"
    assert f"another vo-eval command is writing it (pid {procs[winner].pid} " in errors[loser]
    assert errors[loser].count("\n") == 1
    with open(out / "summary.csv", newline="") as fh:
        trials = {row.split(",")[0] for row in fh.read().splitlines()[1:]}
    assert trials == {winner, *(f"{winner}_{k}" for k in range(2, COPIES + 1))}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["R", "a", "b"]


def test_a_claim_left_by_a_killed_run_is_taken_over(tmp_path: Path) -> None:
    out = tmp_path / "res"
    (tmp_path / ".res.lock").write_text('{"pid": 999999999, "host": "here"}')  # no flock held
    with ResultsFolder(out, force=False) as dest:
        (dest.tmp / "summary.csv").write_text("new\n")
        dest.commit()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["res"]


def test_a_claim_that_disappears_is_not_committed(tmp_path: Path) -> None:
    out = tmp_path / "res"
    with pytest.raises(InputError, match=r"claim .* was removed"):
        with ResultsFolder(out, force=False) as dest:
            (dest.tmp / "summary.csv").write_text("new\n")
            dest.lock.unlink()  # e.g. someone deleted it; another run may hold a new one
            dest.commit()
    assert not out.exists() and list(tmp_path.iterdir()) == []


def test_force_through_a_symlinked_out_replaces_its_target_and_keeps_the_link(
    tmp_path: Path,
) -> None:
    from test_run_parallel import cut_sample, invoke

    trial = cut_sample(tmp_path / "t", 6)
    target = tmp_path / "store" / "results"
    _earlier_result(target)
    link = tmp_path / "R"
    link.symlink_to(target)
    code, _, stderr = invoke("run", trial, "--out", link, "--force", "--no-figures")
    assert code == 0, stderr
    assert link.is_symlink() and link.resolve() == target.resolve()
    assert (target / "trials" / "t" / "frames.csv").exists()
    assert not (target / "trials" / "old").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["R", "store", "t"]
    assert sorted(p.name for p in (tmp_path / "store").iterdir()) == ["results"]


def test_disk_full_while_writing_a_trajectory_is_one_line(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The disk fills up as traj_*.txt is written: exit 2 with one line naming the file, and
    no results folder, temporary file or claim is left."""
    import errno
    import io

    from test_run_parallel import cut_sample, invoke

    trial = cut_sample(tmp_path / "t", 6)
    real_fdopen = os.fdopen

    class Full(io.FileIO):
        def write(self, data: object) -> int:
            raise OSError(errno.ENOSPC, "No space left on device")

    def fdopen(fd: int, *args: object, **kwargs: object) -> object:
        if ".traj_" in os.readlink(f"/proc/self/fd/{fd}"):
            return Full(fd, "wb")
        return real_fdopen(fd, *args, **kwargs)  # type: ignore[call-overload]

    monkeypatch.setattr(os, "fdopen", fdopen)
    code, _, stderr = invoke("run", trial, "--out", tmp_path / "R", "--no-figures")
    assert code == 2 and stderr.count("\n") == 1, stderr
    assert "traj_unweighted.txt: cannot write: No space left on device" in stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["t"]


def test_an_environment_error_anywhere_is_one_line(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import errno

    from test_run_parallel import cut_sample, invoke

    import vo_eval.report.tables as tables

    def full(path: Path, *_: object) -> None:
        raise OSError(errno.ENOSPC, "No space left on device", str(path / "summary.md"))

    monkeypatch.setattr(tables, "write_derived_tables", full)
    trial = cut_sample(tmp_path / "t", 6)
    code, _, stderr = invoke("run", trial, "--out", tmp_path / "R", "--no-figures")
    assert code == 2 and stderr.count("\n") == 1, stderr
    assert "summary.md: No space left on device" in stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["t"]


@pytest.mark.parametrize("umask", [0o022, 0o077])
def test_every_result_file_gets_the_umask_mode(tmp_path: Path, umask: int) -> None:
    from test_run_parallel import cut_sample, invoke

    trial = cut_sample(tmp_path / "t", 6)
    old = os.umask(umask)
    try:
        code, _, stderr = invoke("run", trial, "--out", tmp_path / "R", "--no-figures")
    finally:
        os.umask(old)
    assert code == 0, stderr
    modes = {str(p.relative_to(tmp_path / "R")): p.stat().st_mode & 0o777
             for p in (tmp_path / "R").rglob("*") if p.is_file()}
    assert "summary.csv" in modes and "trials/t/traj_unweighted.txt" in modes
    assert set(modes.values()) == {0o666 & ~umask}, modes


def test_report_takes_the_results_folders_claim(tmp_path: Path) -> None:
    """``report`` writes inside a results folder: while another command holds its claim
    (a ``run --force`` replacing it) report is refused naming it, and while report holds
    it no run replaces the folder under it (report used to fail half-way with "cannot
    write: No such file or directory")."""
    from click.testing import CliRunner
    from vo_eval.cli import main

    out = tmp_path / "R"
    runner = CliRunner()
    assert runner.invoke(main, ["run", str(SAMPLE), "--out", str(out), "--no-figures"]) \
        .exit_code == 0
    before = {p.name: p.read_bytes() for p in out.iterdir() if p.is_file()}
    with ResultsFolder(out, force=True).claimed():
        res = runner.invoke(main, ["report", str(out), "--no-figures"])
        assert res.exit_code == 2 and "another vo-eval command is writing it" in res.stderr
        res = runner.invoke(main, ["run", str(SAMPLE), "--out", str(out), "--force",
                                   "--no-figures"])  # fmt: skip
        assert res.exit_code == 2 and "another vo-eval command is writing it" in res.stderr
    assert {p.name: p.read_bytes() for p in out.iterdir() if p.is_file()} == before
    assert not _partials(tmp_path, "R")  # the claim is released
    assert runner.invoke(main, ["report", str(out), "--no-figures"]).exit_code == 0
