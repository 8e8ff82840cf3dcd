"""Every mutation of ``benchmarks/mutations.py`` still applies to the code as it is.

The README's "all 56 are caught" rests on that script; a refactoring that rewrites a
line a mutation names would otherwise turn it into "does not apply" unseen (four had,
after the percent errors' two sides were folded into one helper).
"""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_every_mutation_names_a_line_that_occurs_once() -> None:
    spec = importlib.util.spec_from_file_location("mutations", ROOT / "benchmarks" / "mutations.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules["mutations"] = module
    try:
        spec.loader.exec_module(module)
    finally:
        del sys.modules["mutations"]
    stale = [
        (m.name, m.path, (ROOT / m.path).read_text(encoding="utf-8").count(m.old))
        for m in module.MUTATIONS
        if (ROOT / m.path).read_text(encoding="utf-8").count(m.old) != 1
    ]
    assert len(module.MUTATIONS) >= 56
    assert stale == []
    for m in module.MUTATIONS:
        assert m.old != m.new and all((ROOT / t.split("::")[0]).is_file() for t in m.tests)
