"""The numeric core (vo_eval/*.py, vo_eval/vo/, vo_eval/eval/, vo_eval/calibration/)
imports no CLI, plotting, table or log libraries; the method (vo_eval/vo/) never imports
the evaluation; and
no module or function grows past what a reader holds in mind (issue 14).

``python tests/test_layers.py`` lists the largest modules and functions.
"""

from __future__ import annotations

import ast
import sys
from pathlib import Path

FORBIDDEN = {"click", "matplotlib", "pandas", "mcap", "mcap_ros2", "rosbags"}
_PKG = Path(__file__).resolve().parents[1] / "vo_eval"
ROOT = _PKG.parent
CORE_PACKAGES = ("vo", "eval", "calibration")  # the numeric core's subpackages
OUTER_PACKAGES = ("io", "report", "app", "sim")
CORE = sorted([*_PKG.glob("*.py"), *(p for d in CORE_PACKAGES for p in _PKG.glob(f"{d}/*.py"))])
# The method never looks at the evaluation: vo/ imports neither eval/ nor the runner.
METHOD_MUST_NOT_IMPORT = ("vo_eval.eval", "vo_eval.runner", "vo_eval.calibration")


def _imports(path: Path) -> set[str]:
    names: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names.update(a.name.split(".")[0] for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module.split(".")[0])
            if node.module.startswith("vo_eval.") and node.module.split(".")[1] in {
                "io",
                "report",
                "cli",
                "app",
            }:
                names.add(node.module)
    return names


def _vo_eval_imports(path: Path) -> set[str]:
    """Every ``vo_eval.*`` module ``path`` imports, at any depth (lazy imports too)."""
    names: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module)
        elif isinstance(node, ast.Import):
            names.update(a.name for a in node.names)
    return {n for n in names if n.startswith("vo_eval.")}


def test_core_modules_exist() -> None:
    rel = {p.relative_to(_PKG).as_posix() for p in CORE}
    assert rel >= {"vo/sensor.py", "vo/kinematics.py", "vo/matching.py", "vo/odometry.py",
                   "eval/evaluation.py", "eval/groundtruth.py", "runner.py"}  # fmt: skip


def test_every_subpackage_is_placed_in_a_layer() -> None:
    """A new subpackage must be placed: numeric core, or one of the outer layers."""
    found = {p.name for p in _PKG.iterdir() if (p / "__init__.py").is_file()}
    assert found == set(CORE_PACKAGES) | set(OUTER_PACKAGES)


def test_method_does_not_import_the_evaluation() -> None:
    bad = {
        p.name: sorted(n for n in _vo_eval_imports(p) if n.startswith(METHOD_MUST_NOT_IMPORT))
        for p in _PKG.glob("vo/*.py")
    }
    assert {k: v for k, v in bad.items() if v} == {}


def test_core_imports_only_numeric_libraries() -> None:
    bad = {
        p.name: sorted(n for n in _imports(p) if n in FORBIDDEN or n.startswith("vo_eval."))
        for p in CORE
    }
    assert {k: v for k, v in bad.items() if v} == {}


# Sizes: a module of vo_eval/ or cli/ at most this many lines, a function (its decorators
# and docstring included, nested functions inside it counted with it) at most this many.
MAX_MODULE_LINES = 700
MAX_FUNCTION_LINES = 100
SOURCES = sorted([*_PKG.rglob("*.py"), *(ROOT / "cli").rglob("*.py")])


def _name(path: Path) -> str:
    return str(path.relative_to(ROOT)) if path.is_relative_to(ROOT) else str(path)


def module_sizes(paths: list[Path] = SOURCES) -> list[tuple[int, str]]:
    """(lines, path) of every module, largest first."""
    return sorted(((len(p.read_text().splitlines()), _name(p)) for p in paths), reverse=True)


def function_sizes(paths: list[Path] = SOURCES) -> list[tuple[int, str]]:
    """(lines from the first decorator to the last line, ``path:line name``) of every
    function and method, largest first."""
    sizes = []
    for path in paths:
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                start = min([node.lineno, *(d.lineno for d in node.decorator_list)])
                where = f"{_name(path)}:{node.lineno} {node.name}"
                sizes.append((int(node.end_lineno or node.lineno) - start + 1, where))
    return sorted(sizes, reverse=True)


def test_the_size_measure_counts_decorators_and_docstrings(tmp_path: Path) -> None:
    sample = tmp_path / "m.py"
    sample.write_text('@a\n@b(\n    1)\ndef f():\n    """Doc."""\n    return 1\n\nx = 2\n')
    # three decorator lines, the def, the docstring, the body; the module: 8 lines
    assert function_sizes([sample]) == [(6, f"{sample}:4 f")]
    assert module_sizes([sample]) == [(8, str(sample))]


def test_no_module_over_the_limit() -> None:
    assert len(SOURCES) > 50 and any("cli/" in str(p) for p in SOURCES)
    over = [(n, p) for n, p in module_sizes() if n > MAX_MODULE_LINES]
    assert over == [], f"modules over {MAX_MODULE_LINES} lines: {over}"


def test_no_function_over_the_limit() -> None:
    over = [(n, f) for n, f in function_sizes() if n > MAX_FUNCTION_LINES]
    assert over == [], f"functions over {MAX_FUNCTION_LINES} lines: {over}"


if __name__ == "__main__":
    top = int(sys.argv[1]) if len(sys.argv) > 1 else 10
    for title, sizes in (("modules", module_sizes()), ("functions", function_sizes())):
        print(f"largest {title} (lines):")
        for n, where in sizes[:top]:
            print(f"  {n:5d}  {where}")
