"""Reports of processed logs: the rerun recording (``view``) and ``report.md`` with plots."""
