"""`hev bench sdp --quick` end to end: the table's shape, and numba's sweep = the numpy reference's."""

from __future__ import annotations

import json
import os
import subprocess

from tests.hev_zygote import HEV_FAST  # a forked `hev` (tests/hev_zygote.py)


def test_bench_sdp_quick_table_and_same_values(tmp_path):
    out = tmp_path / "sdp.json"
    r = subprocess.run([*HEV_FAST, "bench", "sdp", "--quick", "--repeats", "2", "--json", str(out)], cwd=tmp_path,
                       env=dict(os.environ, HEV_NO_PROGRESS="1"), capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-2000:]
    lines = r.stdout.splitlines()
    assert lines[0].startswith("machine: ") and "load" in lines[0] and "numba" in lines[0]
    assert lines[1].startswith("command: hev bench sdp --quick --repeats 2")
    rows = {ln.split()[0]: ln.split() for ln in lines if ln.split()[:1] in (["numba"], ["numpy"])}
    assert set(rows) == {"numba", "numpy"}
    assert rows["numpy"][-1] == "1.0"  # the reference's own ratio
    e2e = next(i for i, ln in enumerate(lines) if ln.startswith("numba cache "))
    assert lines[e2e - 1].startswith("command: hev sdp driver.trips=[")
    # one run with --quick, numba's default cache, no target judged: one cell per column
    assert lines[e2e + 1].split()[:1] == ["default"] and len(lines[e2e + 1].split()) == len(lines[e2e].split()) - 1
    assert lines[e2e + 2] == ""
    assert any(ln.startswith("targets: ") for ln in lines)

    fig = json.loads(out.read_text())
    # the JSON is what the table printed: the ratio per repeat is numpy / numba of that repeat
    sw = fig["sweep"]
    assert len(sw["ratios"]) == 2
    assert all(abs(q - b / a) < 1e-9 * q for q, a, b in zip(sw["ratios"], sw["numba_s"], sw["numpy_s"], strict=True))
    # numba == numpy: the same J', EJ and engine powers on the same J (rounding only)
    same = fig["same"]
    assert same["max_abs_diff_J_g"] < 1e-8 and same["max_abs_diff_EJ_g"] < 1e-8 and same["inf_mismatch"] == 0
    assert same["policy_agree"] > 0.999 and same["finite_J"] == 1.0
    (e,) = fig["end_to_end"]
    assert e["trips"] == 3 and e["converged"] and not e["cache_hit"] and e["error_bound_g"] <= 0.5
    assert 0 < e["stage_s"] < e["wall_s"]
