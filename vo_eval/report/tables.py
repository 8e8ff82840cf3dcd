"""Rendering a results folder's tables: everything here derives from ``summary.csv``.

``summary.md``, ``summary.json`` and ``summary.tex`` are pure functions of
``summary.csv`` and ``run.json`` (read by :mod:`vo_eval.io.summary`, whose columns
:mod:`vo_eval.schema` defines), so ``vo-eval report`` rewrites them byte for byte; the
console table and the per-method aggregate likewise.
"""

from __future__ import annotations

import json
import math
import shlex
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from vo_eval.errors import ReportError
from vo_eval.io.files import atomic_write_together, is_missing
from vo_eval.io.summary import (
    SUMMARY_CSV,
    SUMMARY_JSON,
    SUMMARY_MD,
    SUMMARY_TEX,
    read_run_json,
    read_summary_csv,
    summary_rows,
)
from vo_eval.schema import FAILED, ordered_methods

# --------------------------------------------------------------------------- aggregates


def _finite(values: pd.Series[Any]) -> np.ndarray[Any, np.dtype[np.float64]]:
    arr: np.ndarray[Any, np.dtype[np.float64]] = np.asarray(
        pd.to_numeric(values, errors="coerce"), dtype=np.float64
    )
    finite: np.ndarray[Any, np.dtype[np.float64]] = arr[np.isfinite(arr)]
    return finite


def aggregate(df: pd.DataFrame) -> pd.DataFrame:
    """Per method over trials (Fig. 6/8): mean, spread and within-bound counts.

    Columns: method, trials, then for ``distance`` and ``heading``:
    ``<q>_mean_pct`` (signed mean), ``<q>_std_pct`` (sample std, NaN for one
    trial), ``<q>_mean_abs_pct``, ``<q>_bound_mean_pct``, ``<q>_within`` (count),
    ``<q>_evaluated`` (trials with a finite percentage), and
    ``<q>_improvement_pct``: ``100 (1 - mean|e_m| / mean|e_unweighted|)`` over the
    trials where both are finite (NaN for ``unweighted`` itself or without it).
    """
    rows: list[dict[str, object]] = []
    base = df[df["method"] == "unweighted"].set_index("trial")
    for method in ordered_methods(df["method"]):
        sub = df[df["method"] == method]
        row: dict[str, object] = {"method": method, "trials": int(sub["trial"].nunique())}
        for q in ("distance", "heading"):
            err = _finite(sub[f"{q}_error_pct"])
            row[f"{q}_mean_pct"] = float(err.mean()) if err.size else math.nan
            row[f"{q}_std_pct"] = float(err.std(ddof=1)) if err.size > 1 else math.nan
            row[f"{q}_mean_abs_pct"] = float(np.abs(err).mean()) if err.size else math.nan
            bound = _finite(sub[f"{q}_bound_pct"])
            row[f"{q}_bound_mean_pct"] = float(bound.mean()) if bound.size else math.nan
            row[f"{q}_within"] = int(sub[f"within_{q}_bound"].fillna(False).astype(bool).sum())
            row[f"{q}_evaluated"] = int(err.size)
            improvement = math.nan
            if method != "unweighted" and len(base):
                mine = sub.set_index("trial")[f"{q}_error_pct"]
                pair = pd.concat(
                    [mine.rename("m"), base[f"{q}_error_pct"].rename("u")], axis=1, join="inner"
                ).dropna()
                denom = float(pair["u"].abs().mean()) if len(pair) else math.nan
                if len(pair) and denom > 0:
                    improvement = 100.0 * (1.0 - float(pair["m"].abs().mean()) / denom)
            row[f"{q}_improvement_pct"] = improvement
        ate = _finite(sub["ate_rmse_m"])
        row["ate_mean_m"] = float(ate.mean()) if ate.size else math.nan
        rows.append(row)
    return pd.DataFrame(rows)


# --------------------------------------------------------------------------- text formats


def _fmt(value: object, digits: int, missing: str = "n/a") -> str:
    if is_missing(value):
        return missing
    x = float(value)  # type: ignore[arg-type]
    if math.isinf(x):
        return "inf" if x > 0 else "-inf"
    return f"{x:.{digits}f}"


def _flag(value: object, yes: str, no: str, missing: str) -> str:
    if is_missing(value):
        return missing
    return yes if bool(value) else no


def _get(cfg: Any, *keys: str) -> Any:
    """``cfg[k1][k2]...`` of a ``config_to_dict`` dictionary, None where a key is missing."""
    node = cfg
    for key in keys:
        if not isinstance(node, Mapping) or key not in node:
            return None
        node = node[key]
    return node


def _distinct(df: pd.DataFrame, column: str) -> str | None:
    if column not in df.columns:
        return None
    values = [str(v) for v in dict.fromkeys(df[column]) if not is_missing(v) and str(v) != ""]
    return ", ".join(values) if values else None


_SETUP_KINDS = ("prior", "detector", "vertical", "smoothing", "sensor", "floors")


def _setup_notes(rows: pd.DataFrame, cfg: Any) -> dict[str, str]:
    """How one trial was set up, from its summary rows and its config: one note per item."""
    out: dict[str, str] = {}
    prior = _distinct(rows, "prior") or _get(cfg, "prior", "kind")
    if prior:
        out["prior"] = f"Motion prior: {prior}."
    detector = _distinct(rows, "detector") or _get(cfg, "features", "detector")
    if detector:
        undistort = _get(cfg, "features", "undistort")
        tail = ""
        if undistort is not None:
            tail = "; feature coordinates undistorted" if undistort else "; no undistortion"
        out["detector"] = f"Feature detector: {detector}{tail}."
    # The per-row label says how the vertical was chosen; the config only what was asked.
    vertical = _distinct(rows, "vertical") or _get(cfg, "evaluation", "vertical")
    if vertical:
        out["vertical"] = f"Ground-truth vertical: {vertical}."
    smoothing = _get(cfg, "evaluation", "smoothing")
    if smoothing is not None:
        window = _get(cfg, "evaluation", "smoothing_window_s")
        text = f"Ground-truth smoothing: {smoothing}"
        if smoothing != "none" and window is not None:
            text += f", window {float(window):g} s"
        out["smoothing"] = text + "."
    sensor = _get(cfg, "sensor", "source")
    if sensor:
        out["sensor"] = f"Sensor error model: {sensor}."
    floor_d = _get(cfg, "evaluation", "min_distance_m")
    floor_h = _get(cfg, "evaluation", "min_heading_rad")
    if floor_d is not None and floor_h is not None:
        factor = _get(cfg, "evaluation", "noise_factor")
        noise = (
            f", or below {float(factor):g} × what the mocap noise alone gives "
            "(gt_distance_noise_m, gt_heading_noise_rad)"
            if factor
            else ""
        )
        out["floors"] = (
            f"Percent errors are n/a below {float(floor_d):g} m of travel or "
            f"{float(floor_h):g} rad of turning{noise}."
        )
    return out


_Setup = tuple[str, str, dict[str, str]]  # trial, its sweep run_label (or ""), its notes


def _trials_setup(df: pd.DataFrame, run: Mapping[str, Any]) -> list[_Setup]:
    """Each trial that ran with its setup notes, from its own config in ``run.json``
    (``trials[].config``; a run.json without it: the run's ``config``)."""
    by_name = _trial_entries(run)
    ran = df[df["method"].astype(str) != FAILED]
    out = []
    for trial in dict.fromkeys(str(t) for t in (ran if len(ran) else df)["trial"]):
        entry = by_name.get(trial, {})
        cfg = entry.get("config", run.get("config", {}))
        rows = df[df["trial"].astype(str) == trial]
        out.append((trial, str(entry.get("run_label") or ""), _setup_notes(rows, cfg)))
    return out


def _merged(trials: list[_Setup]) -> list[str]:
    """One line per note every trial shares; a note that differs (a sweep, a manifest's
    configs) once per value, naming the trials it holds for: by their sweep values when
    those decide it, else by name."""
    out: list[str] = []
    for kind in _SETUP_KINDS:
        texts = [setup.get(kind) for _, _, setup in trials]
        if None not in texts and len(set(texts)) == 1:
            out.append(str(texts[0]))
            continue
        per_label: dict[str, set[str | None]] = {}
        for (_, label, _), text in zip(trials, texts, strict=True):
            per_label.setdefault(label, set()).add(text)
        by_label = "" not in per_label and all(len(v) == 1 for v in per_label.values())
        names = [label if by_label else trial for trial, label, _ in trials]
        holders: dict[str, list[str]] = {}
        for name, text in zip(names, texts, strict=True):
            if text is not None and name not in holders.setdefault(text, []):
                holders[text].append(name)
        for text, who in holders.items():
            # A simulated trial's sensor ("simulated: slalom/trial_00") names it already.
            named = len(who) == 1 and text[:-1].endswith(f"/{who[0]}")
            out.append(text if named else f"{text[:-1]} ({_who(who, names)}).")
    return out


def _who(labels: list[str], every: list[str]) -> str:
    """``labels`` in short: in a sweep the ``key=value`` parts they share, when exactly
    these labels have them all (``prior.kind=zero`` for ``prior.kind=zero,matching.k_b=1``
    and ``prior.kind=zero,matching.k_b=2``), else the labels themselves."""
    everywhere = set.intersection(*(set(lb.split(",")) for lb in every))
    common = [
        p
        for p in labels[0].split(",")
        if p not in everywhere and all(p in lb.split(",") for lb in labels)
    ]
    if common and {lb for lb in every if set(common) <= set(lb.split(","))} == set(labels):
        return ",".join(common)
    return "; ".join(labels)


_NOT_PLANAR = "not planar: "  # how the runner's planarity note starts


def notes(df: pd.DataFrame, run: Mapping[str, Any]) -> list[str]:
    """Plain-text notes for a summary: how the run was set up (each trial's own config, so
    a sweep's values are all there), then :func:`watch_notes`."""
    return _merged(_trials_setup(df, run)) + watch_notes(df, run)


def watch_notes(
    df: pd.DataFrame, run: Mapping[str, Any], failures: bool = True
) -> list[str]:
    """What to watch for in a run's numbers (``vo-eval run`` prints them on stderr too):
    planarity (with the trial's measured extent when ``run.json`` has it), each row's
    notes, then each trial's own notes from ``run.json`` (``trials[].notes``: its
    levelling, a sync or window adjustment, options its source ignored) that no row
    repeats; without ``failures``, not the placeholder rows of failed trials (whose
    error the caller says itself)."""
    out: list[str] = []
    if not failures and "method" in df.columns:
        df = df[df["method"].astype(str) != FAILED]
    said = _trial_notes(run)
    planar = df[df["planar_warning"].fillna(False).astype(bool)]
    for trial in dict.fromkeys(str(t) for t in planar["trial"]):
        why = next((n for n in said.get(trial, []) if n.startswith(_NOT_PLANAR)), None)
        if why is None:
            out.append(
                f"Warning: trial {trial} is not planar (out-of-plane motion or tilt above limit)."
            )
        else:
            out.append(f"Warning: trial {trial} is {why}.")
    has_notes = "notes" in df.columns
    out.extend(_row_notes(df) if has_notes else [])
    for trial, texts in said.items():
        # A row's notes are its trial's and its own, joined with "; ": a trial note found
        # in one of them is said already.
        mine = [str(n) for n in df.loc[df["trial"].astype(str) == trial, "notes"]
                if not is_missing(n)] if has_notes else []  # fmt: skip
        out.extend(
            f"{trial}: {n}" for n in texts
            if not n.startswith(_NOT_PLANAR) and not any(n in r for r in mine)
        )
    return out


def _trial_entries(run: Mapping[str, Any]) -> dict[str, Mapping[str, Any]]:
    """``run.json``'s trial entries by name, in the run's order (malformed ones skipped)."""
    entries = run.get("trials")
    return {
        e["name"]: e
        for e in (entries if isinstance(entries, list) else [])
        if isinstance(e, Mapping) and isinstance(e.get("name"), str)
    }


def _trial_notes(run: Mapping[str, Any]) -> dict[str, list[str]]:
    """Each trial's own notes in ``run.json`` (``trials[].notes``), in the run's order."""
    out: dict[str, list[str]] = {}
    for name, e in _trial_entries(run).items():
        texts = e.get("notes")
        if isinstance(texts, list):
            out[name] = [" ".join(t.split()) for t in texts if isinstance(t, str) and t.strip()]
    return out


def note_parts(notes: str) -> list[str]:
    """A row's ``notes`` split into the parts it joined with "; ", but not where the "; "
    is inside brackets (an error message's own "(first at …; it spans …)")."""
    parts, depth, start = [], 0, 0
    for i, ch in enumerate(notes):
        if ch in "([{":
            depth += 1
        elif ch in ")]}":
            depth = max(depth - 1, 0)
        elif ch == ";" and depth == 0 and notes.startswith("; ", i):
            parts.append(notes[start:i])
            start = i + 2
    parts.append(notes[start:])
    return [p.strip() for p in parts if p.strip()]


def _row_notes(df: pd.DataFrame) -> list[str]:
    """Each row's notes once: a row's ``notes`` are its parts joined with "; "; a part
    every method of a trial has is listed once for the trial, each other part once with
    the methods that have it (a part that starts with the method's name without it)."""
    out: list[str] = []
    for trial in dict.fromkeys(str(t) for t in df["trial"]):
        sub = df[df["trial"].astype(str) == trial]
        by_method = {
            str(m): note_parts(str(n))
            for m, n in zip(sub["method"], sub["notes"], strict=True)
            if not is_missing(n) and str(n).strip()
        }
        every = list(by_method.values()) if len(by_method) == len(sub) else []
        shared = [p for p in dict.fromkeys(every[0]) if all(p in ps for ps in every)] if (
            every) else []  # fmt: skip
        out.extend(f"{trial}: {p}" for p in shared)
        # The other parts once each, with the methods that have them.
        methods: dict[str, list[str]] = {}
        for m, parts in by_method.items():
            for p in parts:
                if p not in shared:
                    # An estimate's notes name it ("orb: 40 poses ..."): said by the label.
                    methods.setdefault(p.removeprefix(f"{m}: "), []).append(m)
        out.extend(f"{trial} / {', '.join(ms)}: {p}" for p, ms in methods.items())
    return out


_MD_HEADER = (
    "trial", "method", "frames", "matches/frame", "fallback",
    "dist err %", "dist bound %", "within", "head err %", "head bound %", "within",
    "ATE m", "RPE m/s", "RPE deg/s", "planar",
)


def md_row(cells: Sequence[str]) -> str:
    """A Markdown table row, ``|`` in a cell escaped."""
    return "| " + " | ".join(c.replace("|", "\\|") for c in cells) + " |"


def _provenance(run: Mapping[str, Any]) -> str:
    parts = []
    if isinstance(run.get("tool"), str):
        parts.append(f"Written by {run['tool']}")
    command = run.get("command")
    if isinstance(command, list) and command:
        parts.append("command: `" + shlex.join(str(c) for c in command) + "`")
    elif isinstance(command, str) and command:
        parts.append(f"command: `{command}`")
    return "; ".join(parts) + "." if parts else ""


def summary_markdown(df: pd.DataFrame, run: Mapping[str, Any]) -> str:
    """``summary.md``: the per-trial table, the per-method aggregate and the notes."""
    lines = ["# vo-eval summary", ""]
    provenance = _provenance(run)
    if provenance:
        lines += [provenance, ""]
    lines.append(md_row(_MD_HEADER))
    lines.append("|" + "|".join("---" if i < 2 else "---:" for i in range(len(_MD_HEADER))) + "|")
    for r in summary_rows(df):
        lines.append(
            md_row(
                [
                    str(r["trial"]), str(r["method"]),
                    _fmt(r["frames"], 0), _fmt(r["mean_matches"], 1), _fmt(r["fallback_frames"], 0),
                    _fmt(r["distance_error_pct"], 2), _fmt(r["distance_bound_pct"], 2),
                    _flag(r["within_distance_bound"], "yes", "no", "n/a"),
                    _fmt(r["heading_error_pct"], 2), _fmt(r["heading_bound_pct"], 2),
                    _flag(r["within_heading_bound"], "yes", "no", "n/a"),
                    _fmt(r["ate_rmse_m"], 4), _fmt(r["rpe_trans_m_s"], 4),
                    _fmt(r["rpe_rot_deg_s"], 3), _flag(r["planar_warning"], "warn", "ok", "n/a"),
                ]
            )
        )
    agg = aggregate(df)
    if len(agg):
        lines += ["", "## Per method over trials", ""]
        head = (
            "method", "trials", "dist err % mean ± std", "mean |dist err| %", "within dist",
            "dist improvement %", "head err % mean ± std", "mean |head err| %", "within head",
            "head improvement %", "mean ATE m",
        )
        lines.append(md_row(head))
        lines.append("|---|" + "---:|" * (len(head) - 1))
        for a in agg.to_dict("records"):
            cells = [str(a["method"]), str(a["trials"])]
            for q in ("distance", "heading"):
                mean, std = _fmt(a[f"{q}_mean_pct"], 2), _fmt(a[f"{q}_std_pct"], 2)
                cells += [
                    mean if "n/a" in (mean, std) else f"{mean} ± {std}",
                    _fmt(a[f"{q}_mean_abs_pct"], 2),
                    # a source without bounds (wheel odometry, an estimate): no verdict
                    "–" if is_missing(a[f"{q}_bound_mean_pct"])
                    else f"{a[f'{q}_within']}/{a[f'{q}_evaluated']}",
                    _fmt(a[f"{q}_improvement_pct"], 1, "–"),
                ]
            cells.append(_fmt(a["ate_mean_m"], 4))
            lines.append(md_row(cells))
        lines += [
            "",
            "Improvement: 100 (1 − mean |error| / mean |error| of unweighted) over the "
            "trials both evaluate.",
        ]
    note_lines = notes(df, run)
    if note_lines:
        lines += ["", "## Notes", ""]
        lines += [f"- {n}" for n in note_lines]
    return "\n".join(lines) + "\n"


def _json_safe(value: Any) -> Any:
    """``value`` with non-finite floats as None (strict JSON has no NaN)."""
    if isinstance(value, Mapping):
        return {str(k): _json_safe(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_json_safe(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def summary_json(df: pd.DataFrame, run: Mapping[str, Any]) -> str:
    """``summary.json``: ``{"run": <run.json>, "rows": [<summary.csv rows>]}``, without
    ``run.json``'s ``timing_s`` (it changes from run to run; the rest does not)."""
    provenance = {k: v for k, v in run.items() if k != "timing_s"}
    doc = {"run": _json_safe(provenance), "rows": summary_rows(df)}
    return json.dumps(doc, indent=2, ensure_ascii=False, allow_nan=False) + "\n"


_TEX_SPECIAL = {
    "\\": r"\textbackslash{}", "&": r"\&", "%": r"\%", "$": r"\$", "#": r"\#",
    "_": r"\_", "{": r"\{", "}": r"\}", "~": r"\textasciitilde{}", "^": r"\textasciicircum{}",
}


def tex_escape(text: str) -> str:
    """Escape LaTeX's special characters in plain text."""
    return "".join(_TEX_SPECIAL.get(ch, ch) for ch in text)


def _tex_pct(value: object, within: object) -> str:
    cell = _fmt(value, 2, "--")
    if cell != "--" and not is_missing(within) and not bool(within):
        return rf"\textbf{{{cell}}}"
    return cell


def summary_latex(df: pd.DataFrame) -> str:
    """``summary.tex``: a booktabs table (needs ``\\usepackage{booktabs}``)."""
    lines = [
        "% Generated by vo-eval from summary.csv. Needs \\usepackage{booktabs}.",
        r"\begin{table}[t]",
        r"\centering",
        r"\caption{Visual odometry against motion capture. Percent errors are the slopes of "
        r"zero-intercept fits; bounds are predicted by E24/E25 accumulated by E26/E27. "
        r"Bold: outside the predicted bound.}",
        r"\label{tab:vo-eval-summary}",
        r"\begin{tabular}{llrrrrrrr}",
        r"\toprule",
        r"Trial & Method & $e_{dt}$ (\%) & $d_L$ (\%) & $e_h$ (\%) & $d_\theta$ (\%) "
        r"& ATE (m) & RPE (m/s) & RPE ($^\circ$/s) \\",
        r"\midrule",
    ]
    previous: object = None
    for r in summary_rows(df):
        if previous is not None and r["trial"] != previous:
            lines.append(r"\addlinespace")
        previous = r["trial"]
        cells = [
            tex_escape(str(r["trial"])), tex_escape(str(r["method"]).replace("_", " ")),
            _tex_pct(r["distance_error_pct"], r["within_distance_bound"]),
            _fmt(r["distance_bound_pct"], 2, "--"),
            _tex_pct(r["heading_error_pct"], r["within_heading_bound"]),
            _fmt(r["heading_bound_pct"], 2, "--"),
            _fmt(r["ate_rmse_m"], 4, "--"), _fmt(r["rpe_trans_m_s"], 4, "--"),
            _fmt(r["rpe_rot_deg_s"], 3, "--"),
        ]
        lines.append(" & ".join(cells) + r" \\")
    lines += [r"\bottomrule", r"\end{tabular}", r"\end{table}"]
    return "\n".join(lines) + "\n"


def write_derived_tables(
    results_dir: Path, run: Mapping[str, Any] | None = None, summary: pd.DataFrame | None = None
) -> list[Path]:
    """Write ``summary.md``, ``summary.json`` and ``summary.tex`` from ``summary.csv``.

    The three are written together (:func:`~vo_eval.io.files.atomic_write_together`):
    the old ones are replaced only once all three are written and closed, so one that
    cannot be written (a full disk, a folder of that name) leaves every table as it was.
    The output depends only on ``summary.csv`` and ``run.json`` (if present; ``run`` and
    ``summary`` are their contents when the caller holds them), so rerunning reproduces
    it byte for byte.

    Returns:
        The paths written, in the order above.

    Raises:
        ReportError: ``summary.csv`` or ``run.json`` cannot be read, or a file
            cannot be written.
    """
    results_dir = Path(results_dir)
    df = read_summary_csv(results_dir / SUMMARY_CSV) if summary is None else summary
    run = read_run_json(results_dir) if run is None else run
    outputs = [
        (results_dir / SUMMARY_MD, summary_markdown(df, run)),
        (results_dir / SUMMARY_JSON, summary_json(df, run)),
        (results_dir / SUMMARY_TEX, summary_latex(df)),
    ]
    for path, _ in outputs:  # a folder's replace would fail after others had moved
        if path.is_dir():
            raise ReportError(f"{path}: is a folder, not a file: no table written")
    atomic_write_together([(path, text.encode("utf-8")) for path, text in outputs])
    return [path for path, _ in outputs]


# --------------------------------------------------------------------------- console


def fixed_width(header: Sequence[str], rows: Sequence[Sequence[str]], right: Sequence[bool]) -> str:
    """Rows padded into columns (two spaces apart), a rule under the header."""
    widths = [len(h) for h in header]
    for row in rows:
        widths = [max(w, len(c)) for w, c in zip(widths, row, strict=True)]

    def line(cells: Sequence[str]) -> str:
        parts = [
            c.rjust(w) if r else c.ljust(w) for c, w, r in zip(cells, widths, right, strict=True)
        ]
        return "  ".join(parts).rstrip()

    out = [line(header), "  ".join("-" * w for w in widths)]
    out += [line(row) for row in rows]
    return "\n".join(out)


def render_console(df: pd.DataFrame) -> str:
    """A compact fixed-width table of a summary for the terminal (no trailing newline)."""
    header = (
        "trial", "method", "dist%", "bound%", "ok", "head%", "bound%", "ok",
        "ATE m", "RPE m/s", "planar",
    )
    right = (False, False, True, True, False, True, True, False, True, True, False)
    rows = [
        (
            str(r["trial"]), str(r["method"]),
            _fmt(r["distance_error_pct"], 2, "-"), _fmt(r["distance_bound_pct"], 2, "-"),
            _flag(r["within_distance_bound"], "✓", "✗", "-"),
            _fmt(r["heading_error_pct"], 2, "-"), _fmt(r["heading_bound_pct"], 2, "-"),
            _flag(r["within_heading_bound"], "✓", "✗", "-"),
            _fmt(r["ate_rmse_m"], 4, "-"), _fmt(r["rpe_trans_m_s"], 4, "-"),
            _flag(r["planar_warning"], "WARN", "", "-"),
        )
        for r in summary_rows(df)
    ]
    return fixed_width(header, rows, right)
