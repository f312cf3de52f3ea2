"""The fuzzer on a whole running cell: no input stops an agent or moves the arm,
memory stays bounded, and a real pick succeeds right after."""

from __future__ import annotations

import pytest

from tests.helpers.fuzz import run_cell_fuzz

# Growth allowed per process over the run: the bounds hold it far below what an
# unbounded ring, cache or queue took (hundreds of MB in 30 s).
MAX_RSS_GROWTH_MB = 150


def check(figures, result, report) -> None:
    rows = [f"{key}: {n} inputs" for key, n in figures.inputs.items()]
    rows += [f"{name}: RSS {figures.rss_mb_before[name]:.0f} -> {figures.rss_mb_after[name]:.0f} MB"
             for name in figures.rss_mb_before]
    report("\n".join(["fuzz figures:", *rows, f"crashes {figures.crashes}, motions {figures.motions}, "
                      f"pick after: {result.status} ({result.reason})"]))
    assert figures.crashes == 0
    assert figures.motions == 0
    assert all(n > 0 for n in figures.inputs.values())
    for name, before in figures.rss_mb_before.items():
        assert figures.rss_mb_after[name] - before < MAX_RSS_GROWTH_MB, (name, before, figures.rss_mb_after[name])
    assert result.status == "succeeded", result.reason


def test_fuzzing_every_key_stops_nothing_and_moves_nothing(tmp_path, capsys) -> None:
    figures, result = run_cell_fuzz(tmp_path, seconds_per_key=1.0, log=lambda _s: None)
    with capsys.disabled():
        check(figures, result, print)


@pytest.mark.slow
def test_fuzzing_30_s_per_key(tmp_path, capsys) -> None:
    figures, result = run_cell_fuzz(tmp_path, seconds_per_key=30.0, log=lambda _s: None)
    with capsys.disabled():
        check(figures, result, print)
