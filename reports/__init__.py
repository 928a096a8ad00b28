"""Analysis of per-sample evaluation records and HTML reports."""
