"""The benchmarks are not run by the tests (speed is measured, not asserted), but they must
keep importing what the package offers: a moved name broke `make bench` once."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pandas as pd
import pytest

BENCH = Path(__file__).resolve().parent.parent / "benchmarks"


@pytest.mark.parametrize("path", sorted(BENCH.glob("*.py")), ids=lambda p: p.stem)
def test_every_benchmark_imports(path):
    import os

    saved = dict(os.environ)  # a benchmark may set thread counts when it loads
    try:
        spec = importlib.util.spec_from_file_location(f"bench_{path.stem}", path)
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)  # definitions only: main() runs under __main__
    finally:
        os.environ.clear()
        os.environ.update(saved)
    assert callable(getattr(module, "main", None)), f"{path.name} has no main()"


def _load_targets():
    spec = importlib.util.spec_from_file_location("bench_targets", BENCH / "targets.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_targets_read_the_newest_run_of_every_stage():
    targets = _load_targets()
    rows = [("05_learning", "full", 2000.0, "2026-01-01T00:00:00Z"),  # an older, slower run
            ("05_learning", "full", 800.0, "2026-01-02T00:00:00Z"),
            ("06_wiping", "full", 200.0, "2026-01-02T00:10:00Z"),
            ("07_mixing", "full", 500.0, "2026-01-02T00:20:00Z"),
            ("08_shaking", "full", 80.0, "2026-01-02T00:30:00Z"),
            ("book", "-", 20.0, "2026-01-02T00:31:00Z")]  # fmt: skip
    t = pd.DataFrame(rows, columns=["stage", "profile", "seconds", "finished_utc"])
    lines = targets.report(t, ci_seconds=3000.0)
    text = "\n".join(lines)
    assert "timings of: full" in lines[0]
    line = {ln.split("  ")[0].strip(): ln for ln in lines[2:]}
    training = line["training, all models (05)"]
    assert "13.3 m" in training and training.endswith("met")
    assert "missed by 1.19x" in line["mixing protocol (07)"]  # 500 s against 420
    assert "13.0 m" in line["protocol chapters 06-08"] and "missed by 1.08x" in text
    assert "26.7 m" in line["make reproduce, every stage"]  # 800 + 200 + 500 + 80 + 20 s
    assert "missed by 1.11x" in line[".ci/run"]
    # a stage the timings lack is said, not counted as zero
    lines = targets.report(t[t.stage != "07_mixing"])
    assert any("not in these timings" in ln and "mixing" in ln for ln in lines)


def test_the_scaling_table_reaches_the_page_at_fixed_decimals():
    spec = importlib.util.spec_from_file_location("bench_protocol", BENCH / "bench_protocol.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    raw = pd.DataFrame({"executor": ["1 worker", "2 workers"], "workers": [1, 2],
                        "trials": [16, 16], "simulated_s": [192.0, 192.0],
                        "wall_s": [5.126026902999001, 2.698101706999296],
                        "sim_per_wall": [37.45590954422609, 71.1611424809977],
                        "speedup": [1.0, 1.899864222946559]})  # fmt: skip
    page = module.page_table(raw)
    assert page.wall_s.tolist() == ["5.13", "2.70"]
    assert page.sim_per_wall.tolist() == ["37.5", "71.2"]
    assert page.speedup.tolist() == ["1.00", "1.90"]
    assert page.workers.tolist() == [1, 2] and raw.wall_s.iloc[1] == 2.698101706999296
    # the published file on the Reproducibility page holds no long float
    text = (BENCH.parent / "book" / "_static" / "bench" / "scaling.csv").read_text()
    assert not any(len(tok.split(".")[-1]) > 2 for tok in text.replace("\n", ",").split(",")
                   if tok.replace(".", "").isdigit())  # fmt: skip
