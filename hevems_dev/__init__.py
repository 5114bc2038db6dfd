"""What maintains this repository and is not `hev`: never in the wheel, never imported by
`hevems_cli` or `pipelines` (tests/unit/test_architecture.py), run from a checkout
(`PYTHONPATH=. python -m hevems_dev.NAME`, or `make docs` / `make docs-check`).

- `docs`: the generated blocks of README.md, BENCHMARKS.md and docs/*.md (`python -m hevems_dev.docs`);
- `samples`: rewrites the shipped synthetic 10 Hz logs of data/raw/can10hz_sample;
- `probes`: the measurements behind claims in docs/ that are not a `hev` command, each on public
  API and config keys only, each with a test in tests/integration/lab/ (docs/ARCHITECTURE.md, "Product and lab").
"""
