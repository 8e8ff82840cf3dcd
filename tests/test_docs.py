"""The docs name what exists: every module, function and file that README.md, docs/*.md
and the docstrings refer to resolves in the code as it is (issue 14 item 7).

Checked: every dotted ``vo_eval.x.y`` anywhere; in the Markdown, every backticked
reference that starts with a package (``app.run.run_trial``, ``io/source.READERS``,
``cli/_common.handle_errors``) or is a path into the repository (``vo_eval/io/tum.py``,
``report/``). Config keys (``evaluation.gt_file``) and file names (``frames.csv``) start
with neither and are left alone.
"""

from __future__ import annotations

import importlib
import re
from pathlib import Path
from types import ModuleType

ROOT = Path(__file__).resolve().parents[1]
MARKDOWN = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
SOURCES = sorted([*(ROOT / "vo_eval").rglob("*.py"), *(ROOT / "cli").rglob("*.py")])
PACKAGES = ("app", "io", "report", "sim", "calibration", "cli")  # of vo_eval
TOP = ("vo_eval", "cli", "tests", "benchmarks", "configs", "docs", "datasets", "ci")

_DOTTED = re.compile(r"\bvo_eval(?:\.[A-Za-z_]\w*)+")
_TICKED = re.compile(r"`([A-Za-z_][\w./]*)`")


def _module(name: str) -> ModuleType | None:
    try:
        return importlib.import_module(name)
    except ModuleNotFoundError as exc:
        if exc.name is not None and name.startswith(exc.name):
            return None  # the module itself is missing, not one it imports
        raise


def resolves(dotted: str) -> bool:
    """Does ``vo_eval.a.b.c`` name a module, or an attribute of one?"""
    parts = dotted.split(".")
    for i in range(len(parts), 0, -1):
        obj: object = _module(".".join(parts[:i]))
        if obj is None:
            continue
        for attr in parts[i:]:
            if not hasattr(obj, attr):
                return False
            obj = getattr(obj, attr)
        return True
    return False


def _as_dotted(ref: str) -> str:
    """``io/source.READERS`` → ``vo_eval.io.source.READERS``; ``cli/_common.x`` →
    ``vo_eval.cli._common.x`` (the cli package is installed as ``vo_eval.cli``)."""
    ref = ref.removesuffix(".py").rstrip("/").replace("/", ".")
    return ref if ref.startswith("vo_eval.") else f"vo_eval.{ref}"


def _path_exists(ref: str) -> bool:
    """A path from the repository root or from ``vo_eval/`` (``io/results.py``), or a bare
    module name (``features.py``) somewhere in the code."""
    base = ref.rstrip("/")
    if "/" not in ref and ref.endswith(".py"):
        return any(p.name == base for p in [*SOURCES, *(ROOT / "benchmarks").glob("*.py")])
    return (ROOT / base).exists() or (ROOT / "vo_eval" / base).exists()


def _ticked_is_broken(ref: str) -> bool:
    first = re.split(r"[./]", ref)[0]
    if first not in (*TOP, *PACKAGES) and not ("/" not in ref and ref.endswith(".py")):
        return False  # a config key, an output file or folder
    if ref.endswith((".py", "/")) or ("/" in ref and first in TOP and "." not in ref):
        return not _path_exists(ref)
    if "/" in ref and _path_exists(ref):
        return False  # a data file: configs/tum_fr1.toml
    return first in PACKAGES and not resolves(_as_dotted(ref))


def broken_references() -> list[tuple[str, str]]:
    """(file, reference) for every reference that does not resolve."""
    bad = []
    for path in [*MARKDOWN, *SOURCES]:
        text = path.read_text(encoding="utf-8")
        where = str(path.relative_to(ROOT))
        bad += [(where, m.group(0)) for m in _DOTTED.finditer(text) if not resolves(m.group(0))]
        if path.suffix == ".md":
            bad += [(where, r) for r in _TICKED.findall(text) if _ticked_is_broken(r)]
    return bad


def test_the_checker_catches_a_wrong_name() -> None:
    assert resolves("vo_eval.io.source.open_source")
    assert not resolves("vo_eval.io.source.no_such_function")
    assert not resolves("vo_eval.no_such_module")
    assert resolves(_as_dotted("io/source.READERS")) and resolves(_as_dotted("cli._common"))
    assert not _path_exists("vo_eval/io/mcap_reader.py")  # the module before issue 14
    assert _ticked_is_broken("io/mcap_reader.py") and _ticked_is_broken("mcap_reader.py")
    assert _ticked_is_broken("app.run.no_such_function")
    assert not _ticked_is_broken("evaluation.gt_file")  # a config key
    assert not _ticked_is_broken("io/source.READERS") and not _ticked_is_broken("report/")


def test_every_reference_in_the_docs_resolves() -> None:
    assert broken_references() == []


def test_architecture_lists_every_module() -> None:
    text = (ROOT / "docs" / "ARCHITECTURE.md").read_text(encoding="utf-8")
    index = text[text.index("## Module index") :]
    missing = [str(p.relative_to(ROOT)) for p in SOURCES if f"`{p.relative_to(ROOT)}`" not in index]
    assert missing == []
