"""NAME -> (file, producer, kind, tolerance) of every generated block."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from hevems_dev.docs import producers
from hevems_dev.docs.producers import Made
from hevems_dev.docs.runs import Runs

FAST, SLOW = "fast", "slow"


@dataclass(frozen=True)
class Block:
    name: str
    path: str  # relative to the repository root
    produce: Callable[[Runs], Made]
    kind: str = FAST
    # numbers, relative (text is compared exactly); None: not comparable (timings, training), so a
    # slow block with a tolerance is checked by `python -m hevems_dev.docs --check --slow`, one without never
    rel_tol: float | None = 1e-3


BLOCKS = (
    Block("rule-udds", "README.md", producers.rule_udds),
    Block("cli-errors", "README.md", producers.cli_errors, rel_tol=0.0),
    Block("demo", "README.md", producers.demo, kind=SLOW, rel_tol=None),
    Block("dp-figures", "docs/dp.md", producers.dp_figures),
    Block("ingest-counts", "docs/ingest.md", producers.ingest_counts, rel_tol=0.0),
    Block("ingest-cycles", "docs/ingest.md", producers.ingest_cycles),
    Block("ingest-files", "docs/ingest.md", producers.ingest_files, rel_tol=0.0),
    Block("dp-files", "docs/dp.md", producers.dp_files, rel_tol=0.0),
    Block("advisor-udds", "docs/vehicles.md", producers.advisor_udds),
    Block("ecms-vs-dp", "docs/controllers.md", producers.ecms_vs_dp, kind=SLOW),
    Block("ecms-k-p", "docs/controllers.md", producers.ecms_k_p, kind=SLOW),
    Block("ecms-grid-step", "docs/controllers.md", producers.ecms_grid_step, kind=SLOW),
    Block("bench-ingest", "BENCHMARKS.md", producers.bench("ingest"), kind=SLOW, rel_tol=None),
    Block("bench-dp", "BENCHMARKS.md", producers.bench("dp"), kind=SLOW, rel_tol=None),
    Block("bench-sdp", "BENCHMARKS.md", producers.bench("sdp"), kind=SLOW, rel_tol=None),
    Block("bench-eval", "BENCHMARKS.md", producers.bench("eval"), kind=SLOW, rel_tol=None),
    Block("bench-train", "BENCHMARKS.md", producers.bench("train"), kind=SLOW, rel_tol=None),
    Block("bench-scale", "BENCHMARKS.md", producers.bench("scale"), kind=SLOW, rel_tol=None),
)
BY_NAME = {b.name: b for b in BLOCKS}
# files whose prose is scanned for "`key` defaults to VALUE" claims (hevems_dev.docs.defaults)
PROSE = ("README.md", "BENCHMARKS.md", "docs/*.md")
