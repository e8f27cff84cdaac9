"""Many scenes at once: evaluation into rows (`evaluation`, `rows`), tables (`table`), a
Dask cluster (`distributed`) and summaries (`report`).
"""
