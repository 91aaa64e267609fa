"""Studies: the scripts that reproduce the thesis' figures and measure what the model and the
lab conditions change (docs/baselines.md, docs/hp_noise.md, docs/lab.md, docs/model.md).

Each module runs as ``python -m studies.NAME`` from the repository root; the speed and cost
scripts are in ``benchmarks/``.
"""
