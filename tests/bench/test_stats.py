import math

import pytest
from scipy.optimize import brentq

from afford.bench.engine.stats import Z_95, format_rate, wilson_interval


def wilson_by_inversion(k, n, z=Z_95):
    """Independent construction: the p0 where the score test |p - p0| = z sqrt(p0 (1 - p0) / n)."""
    p = k / n
    f = lambda p0: (p - p0) ** 2 - z * z * p0 * (1 - p0) / n  # noqa: E731
    lo = 0.0 if k == 0 else brentq(f, 1e-12, p - 1e-12)
    hi = 1.0 if k == n else brentq(f, p + 1e-12, 1 - 1e-12)
    return lo, hi


def test_wilson_textbook_value():
    # 8 successes of 10: the 95% Wilson interval is [0.4902, 0.9433]
    lo, hi = wilson_interval(8, 10)
    assert (round(lo, 4), round(hi, 4)) == (0.4902, 0.9433)


@pytest.mark.parametrize("k, n", [(0, 20), (20, 20), (9, 11), (1, 2), (13, 50), (7, 7)])
def test_wilson_matches_score_test_inversion(k, n):
    assert wilson_interval(k, n) == pytest.approx(wilson_by_inversion(k, n), abs=1e-9)


def test_wilson_edges_and_errors():
    assert wilson_interval(0, 20)[0] == 0.0 and wilson_interval(20, 20)[1] == 1.0
    assert math.isclose(wilson_interval(0, 20)[1], 1 - wilson_interval(20, 20)[0])
    with pytest.raises(ValueError, match="at least one trial"):
        wilson_interval(0, 0)
    with pytest.raises(ValueError, match="successes must be in"):
        wilson_interval(11, 10)


def test_format_rate():
    assert format_rate(8, 10) == "80.0% [49.0, 94.3] (8/10)"


def test_result_table_records_provenance(tmp_path):
    from afford.bench.engine.results import ResultTable

    table = ResultTable("demo", "A table", ["task", "success"], rows=[["T1", "80%"]], command="afford bench x")
    md = table.write(tmp_path, wall_time_s=90).read_text()
    assert "afford bench x" in md and "git commit:" in md and "cores" in md and "1.5 min" in md
    assert "| T1 | 80% |" in md
    assert (tmp_path / "demo.csv").read_text().splitlines() == ["task,success", "T1,80%"]


def test_result_table_states_the_cells_own_time(tmp_path):
    """A rerun from the cache takes seconds; the file still says what the cells cost."""
    from afford.bench.engine.results import ResultTable

    table = ResultTable("demo", "A table", ["task"], command="afford bench x")
    md = table.write(tmp_path, wall_time_s=3, records=[{"wall_s": 120.0}, {"wall_s": 240.0}]).read_text()
    assert "wall time: 0.1 min this run; evaluating its 2 cells took 6.0 min of worker time" in md
    assert "worker time" not in table.write(tmp_path, wall_time_s=3).read_text()
