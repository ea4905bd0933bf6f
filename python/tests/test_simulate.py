"""biped_nmpc.simulate against `cargo xtask walk` (its own process and CSV
writer): the same log bit for bit, timing columns (*_ms) excluded."""

from __future__ import annotations

import csv
import json
import threading
import time
from pathlib import Path

import numpy as np
import pytest

import biped_nmpc as bn
from conftest import SCENARIOS, xtask

# values that are wall-clock times, not results
TIMING_SUMMARY_KEYS = {
    "solve_time_ms",
    "tick_time_ms",
    "preparation_time_ms",
    "timing_ms",
    "wall_time_s",
    "real_time_factor",
}


def short_scenario(tmp: Path, name: str = "paper.ron", steps: int = 2) -> Path:
    """A copy of a scenario file with fewer steps and the solver's time
    budget at 60 s instead of 0.5 s, so that a loaded machine cannot turn a
    converged tick into time_limit in one of two runs compared (the budget
    is never reached otherwise: the results are those of the file)."""
    text = (SCENARIOS / name).read_text()
    assert text.count("steps: 10,") == 1, "the scenario file changed shape"
    assert text.count("time_limit: 0.5)") == 1, "the scenario file changed shape"
    out = tmp / f"short-{name}"
    text = text.replace("steps: 10,", f"steps: {steps},").replace("time_limit: 0.5)", "time_limit: 60.0)")
    out.write_text(text)
    return out


def read_csv(path: Path):
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    return rows[0], rows[1:]


def cell(value, text: str) -> bool:
    if isinstance(value, (bool, np.bool_)):
        return text == ("true" if value else "false")
    if isinstance(value, (int, np.integer)):
        return text == str(int(value))
    if isinstance(value, (float, np.floating)):
        # the CSV has the shortest round-trip text: float(text) is exact
        return float(text) == float(value) or (np.isnan(value) and text == "NaN")
    return text == str(value)


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("walk")
    path = short_scenario(tmp)
    out = tmp / "out"
    xtask(["walk", "--scenario", path, "--out", out, "--no-compare", "--no-report", "--quiet"])
    py = bn.simulate(bn.Scenario.load(path), as_frame=False)
    return out, py


def test_log_equals_xtask_walk_bit_for_bit(runs):
    out, py = runs
    header, rows = read_csv(out / "log.csv")
    assert list(py.log.keys()) == header
    n = len(rows)
    assert n > 150, f"only {n} ticks"
    compared = 0
    for j, name in enumerate(header):
        col = py.log[name]
        assert len(col) == n, name
        if name.endswith("_ms"):
            continue
        bad = [i for i in range(n) if not cell(col[i], rows[i][j])]
        assert not bad, f"column {name}: rows {bad[:5]} differ, e.g. {col[bad[0]]!r} vs {rows[bad[0]][j]!r}"
        compared += 1
    assert compared == len(header) - 6


def test_events_and_summary_equal_xtask_walk(runs):
    out, py = runs
    header, rows = read_csv(out / "events.csv")
    assert header == list(py.events.keys())
    assert len(rows) == len(py.events["t"]) >= 3
    for i, r in enumerate(rows):
        assert float(r[0]) == py.events["t"][i]
        assert int(r[1]) == py.events["step"][i]
        assert r[2] == py.events["kind"][i]
        assert r[3] == py.events["detail"][i].replace('"', "'")
    summary = json.loads((out / "summary.json").read_text())
    for k in set(summary) - TIMING_SUMMARY_KEYS:
        assert py.summary[k] == summary[k], k
    assert py.summary["status"] == "completed"
    assert py.summary["steps_completed"] == 2


def test_dataframe_has_the_same_columns_and_values(runs):
    pd = pytest.importorskip("pandas")
    _, py = runs
    r = bn.simulate(py.scenario)
    assert isinstance(r.log, pd.DataFrame)
    assert list(r.log.columns) == list(py.log.keys())
    for name in ["t", "theta1", "tau5", "td_hat3", "hip_y", "max_slack", "step"]:
        np.testing.assert_array_equal(r.log[name].to_numpy(), py.log[name])
    assert list(r.log["phase"]) == list(py.log["phase"])
    assert set(r.log["phase"]) == {"ssp", "dsp"}


def test_the_gil_is_released_while_simulating(tmp_path):
    """Another Python thread keeps running while simulate() runs.

    The run happens in a worker thread between two timestamps; the main
    thread stamps the clock about once a millisecond. With the GIL held for
    the whole run no stamp could fall inside the run (the main thread could
    only stamp before and after it), so the largest gap between stamps
    inside it would be the whole run. Released, the gaps are the sleeps.
    The check compares the gap with the run's own length, not with a fixed
    time, so a slow or loaded machine does not change the verdict."""
    sc = bn.Scenario.load(short_scenario(tmp_path, steps=2))
    span = {}

    def run():
        span["start"] = time.perf_counter()
        bn.simulate(sc, as_frame=False)
        span["end"] = time.perf_counter()

    worker = threading.Thread(target=run)
    stamps = [time.perf_counter()]
    worker.start()
    while worker.is_alive():
        time.sleep(0.001)
        stamps.append(time.perf_counter())
    worker.join()
    start, end = span["start"], span["end"]
    inside = [start] + [s for s in stamps if start < s < end] + [end]
    gap = max(b - a for a, b in zip(inside, inside[1:]))
    run_s = end - start
    assert len(inside) > 3, f"no stamp inside the {run_s:.3f} s run"
    assert gap < 0.5 * run_s, f"largest gap {gap:.3f} s of a {run_s:.3f} s run"


def test_overrides_as_walk_flags(tmp_path):
    sc = bn.Scenario.load(short_scenario(tmp_path, steps=1))
    r = bn.simulate(sc, ndo=False, backend="riccati-rti", as_frame=False)
    assert r.summary["ndo"] is False
    assert r.summary["backend"].startswith("riccati")
    assert np.all(r.log["td_hat1"] == r.log["td_hat1"])  # finite log
