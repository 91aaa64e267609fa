"""Build tools of the repository: ``python tools/build_tables.py`` rebuilds the plant's lookup tables."""
