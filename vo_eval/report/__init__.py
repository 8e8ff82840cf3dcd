"""Reports: tables and figures from a results folder (pandas, matplotlib ``Figure`` + Agg).

- :mod:`~vo_eval.report.tables` — ``summary.{md,json,tex}`` and the console table,
  rendered from ``summary.csv`` (written and read by :mod:`vo_eval.io.summary`);
- :mod:`~vo_eval.report.metrics` — the metrics ``compare`` and ``check`` judge, the one
  reader of them and the one verdict on a pair of values;
- :mod:`~vo_eval.report.figures` — Fig. 5/7 and 6/8, trajectories, matches per frame;
- :mod:`~vo_eval.report.bounds_map` — Fig. 9, predicted errors over the field of view;
- :mod:`~vo_eval.report.render` — ``vo-eval report``: re-render a folder, no recompute;
- :mod:`~vo_eval.report.compare` — ``vo-eval compare``: two runs side by side;
- :mod:`~vo_eval.report.check` — ``vo-eval check``: the CI regression gate.
"""
