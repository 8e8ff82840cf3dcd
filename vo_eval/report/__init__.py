"""Reports: tables and figures from a results folder (pandas, matplotlib ``Figure`` + Agg)."""
