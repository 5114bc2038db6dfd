"""`python -m hevems_dev.docs`: the generated blocks of README.md, BENCHMARKS.md and docs/*.md.

The last test is `make docs-check`: it re-runs every fast block (DP, simulate, ingest, CLI errors)
and the config defaults stated in prose, and fails where the docs no longer match a fresh run (its
stages in this process, the CLI error examples as processes).
"""

from __future__ import annotations

import shutil
import subprocess
import sys
import types
from pathlib import Path

import pytest

from hevems_cli.errors import HevError
from hevems_dev.docs import compare, defaults, driver, markers
from hevems_dev.docs.producers import Made, demo_reading
from hevems_dev.docs.registry import BLOCKS, FAST, Block
from hevems_dev.docs.runs import Runs

REPO = Path(__file__).resolve().parents[2]


# ---- markers ----------------------------------------------------------------------------------------

def test_replace_block_rewrites_only_between_its_markers():
    text = "a\n<!-- hev-docs:begin x -->\nold\n<!-- hev-docs:end x -->\nb\n<!-- hev-docs:begin y -->\nkeep\n<!-- hev-docs:end y -->\n"
    new = markers.replace_block(text, "x", "new")
    assert new == text.replace("old", "new")
    assert markers.read_blocks(new) == {"x": "new\n", "y": "keep\n"}


def test_unterminated_and_missing_blocks_are_one_line_errors():
    with pytest.raises(HevError, match="'x' has no matching"):
        markers.read_blocks("<!-- hev-docs:begin x -->\ntext\n", "README.md")
    with pytest.raises(HevError, match="README.md: no block 'z'"):
        markers.replace_block("no markers here\n", "z", "body", "README.md")


# ---- comparison -------------------------------------------------------------------------------------

def test_numbers_are_split_out_but_identifiers_stay_text():
    text, numbers = compare.split_numbers("| cycle1 | 1,813 s | 245.70 g | -0.93 | cmap_4113492_1 |")
    assert numbers == [1813.0, 245.70, -0.93]
    assert "cycle1" in text[0] and "cmap_4113492_1" in text[-1]


def test_differences_use_the_relative_tolerance_and_text_exactly():
    old = "| udds | 245.70 | 2.769 |"
    # 245.70 -> 245.72 is 8.1e-5 relative: inside 1e-4, outside 1e-5
    assert compare.differences(old, "| udds | 245.72 | 2.769 |", 1e-4) == []
    assert compare.differences(old, "| udds | 245.72 | 2.769 |", 1e-5) != []
    assert compare.differences(old, "| hwfet | 245.70 | 2.769 |", 1.0) != []  # text never has a tolerance
    assert "2 lines in the docs, 1 from the run" in compare.differences("a\nb", "a", 0.0)[0]


def test_check_reports_a_changed_figure(tmp_path):
    (tmp_path / "README.md").write_text("<!-- hev-docs:begin t -->\nold\n<!-- hev-docs:end t -->\n")
    block = Block("t", "README.md", lambda _runs: Made(("hev simulate",), "fuel 251.0 g"), FAST, 1e-3)
    runs = Runs(tmp_path)
    assert driver.write_block(block, runs, tmp_path)
    assert driver.check_block(block, runs, tmp_path) == []
    block2 = Block("t", "README.md", lambda _runs: Made(("hev simulate",), "fuel 252.0 g"), FAST, 1e-3)
    (diff,) = driver.check_block(block2, runs, tmp_path)
    assert "README.md [t] line 3: 251 -> 252" in diff


# ---- config defaults in prose ------------------------------------------------------------------------

def test_default_claims_are_checked_against_the_composed_configs():
    spread = defaults.lookup(defaults.composed()[-1][1], "train.soc_initial_spread")
    good = f"`train.soc_initial_spread` defaults to {spread}."
    assert defaults.check_text(good, "x.md") == []
    (bad,) = defaults.check_text("`train.soc_initial_spread` defaults to 7.", "x.md")
    assert "x.md:1: `train.soc_initial_spread` stated default 7" in bad
    (unknown,) = defaults.check_text("`train.no_such_key` (default 3)", "x.md")
    assert "in no composed config" in unknown


# ---- the demo block's reading line -------------------------------------------------------------------

def test_demo_reading_is_computed_from_the_summary():
    summary = {"soc_initial": 0.6, "methods": {
        "dp": {"kind": "dp", "cost_total": 100.0, "pct_of_dp": 100.0, "soc_final": 0.595},
        "rule": {"kind": "rule", "cost_total": 150.0, "pct_of_dp": 90.0, "soc_final": 0.61},
        "a": {"kind": "policy", "cost_total": 105.0, "pct_of_dp": 97.0, "soc_final": 0.588}}}
    line = demo_reading(summary)
    assert "rule 1.50×, a 1.05×" in line
    assert "rule 90.0 %, a 97.0 %" in line
    assert "0.012" in line  # |0.588 - 0.6|: the agent only, not the rule's 0.01


def test_every_block_is_registered_once_and_has_its_markers():
    assert len({b.name for b in BLOCKS}) == len(BLOCKS)
    assert driver.check_markers(REPO) == []


# ---- make docs-check ----------------------------------------------------------------------------------

def _stages_in_this_process(monkeypatch) -> None:
    """`Runs.hev`'s `hev` commands run in this process (tests/inprocess.py), except the README's
    error examples, whose block quotes what a whole process prints; other commands (git) as before."""
    from hevems_dev.docs import runs as runs_module
    from hevems_dev.docs.producers import ERROR_EXAMPLES
    from tests.inprocess import run_hev

    def run(cmd, cwd=None, env=None, **kwargs):
        exe = runs_module.hev_executable()
        args = tuple(cmd[len(exe):])
        if list(cmd[:len(exe)]) != exe or args in ERROR_EXAMPLES:
            return subprocess.run(cmd, cwd=cwd, env=env, **kwargs)
        return run_hev(*args, cwd=cwd, env=env)

    monkeypatch.setattr(runs_module, "subprocess",
                        types.SimpleNamespace(run=run, TimeoutExpired=subprocess.TimeoutExpired))


@pytest.mark.slow
def test_docs_check_fast_blocks_match_a_fresh_run(monkeypatch):
    _stages_in_this_process(monkeypatch)
    problems = driver.run(driver.Options(root=REPO, check=True), log=lambda _line: None)
    assert problems == []


def test_a_marker_quoted_in_prose_is_not_a_block():
    text = "Blocks sit between `<!-- hev-docs:begin NAME -->` markers.\n<!-- hev-docs:begin x -->\nb\n<!-- hev-docs:end x -->\n"
    assert markers.read_blocks(text) == {"x": "b\n"}


def test_a_claim_at_the_end_of_a_sentence_is_read_whole():
    ((_line, key, value, strict),) = defaults.claims("The key `ecms.k_p` defaults to 2000.")
    assert (key, value, strict) == ("ecms.k_p", "2000", True)


def test_docs_check_exits_1_naming_the_block_that_differs(tmp_path):
    for rel in ("README.md", "BENCHMARKS.md", *(str(p.relative_to(REPO)) for p in (REPO / "docs").glob("*.md"))):
        (tmp_path / rel).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy(REPO / rel, tmp_path / rel)
    readme = tmp_path / "README.md"
    readme.write_text(readme.read_text().replace("(exit code 2)", "(exit code 3)", 1))
    res = subprocess.run([sys.executable, "-m", "hevems_dev.docs", "--check", "--only", "cli-errors", "--root",
                          str(tmp_path)], cwd=REPO, capture_output=True, text=True)
    assert res.returncode == 1, res.stderr
    (line,) = [ln for ln in res.stderr.splitlines() if "[cli-errors]" in ln]
    assert "README.md [cli-errors] line" in line and "3 -> 2" in line
