"""The one rate pacer: the rate holds at a coarse tick and after stalls, and a sleeping loop keeps to the grid."""

from __future__ import annotations

import numpy as np
import pytest

from shared.errors import ConfigError
from shared.pacing import RatePacer


def published(timer: RatePacer, ticks_s) -> list[float]:
    return [float(t) for t in ticks_s if timer.due(float(t))]


def test_rate_holds_when_ticks_do_not_divide_the_period() -> None:
    # The sim loop ticks every 4 ms at real time; 60 Hz is not a multiple of it.
    times = published(RatePacer(60.0), np.arange(0.0, 2.0, 0.004))
    assert 119 <= len(times) <= 121
    assert max(np.diff(times)) <= 1 / 60 + 0.004 + 1e-9


def test_a_short_stall_is_caught_up() -> None:
    ticks = np.concatenate([np.arange(0.0, 0.5, 0.004), np.arange(0.56, 1.0, 0.004)])  # 60 ms without a tick
    times = published(RatePacer(60.0), ticks)
    assert len(times) >= 59


def test_a_long_stall_restarts_the_schedule_instead_of_flooding() -> None:
    timer = RatePacer(60.0, max_lag_s=0.1)
    published(timer, np.arange(0.0, 0.5, 0.004))
    after = published(timer, np.arange(2.0, 2.1, 0.004))  # 1.5 s without a tick
    assert len(after) <= 8  # ~0.1 s at 60 Hz, not 90 samples at once
    assert after[0] == pytest.approx(2.0)


def test_speeding_up_does_not_wait_out_the_slow_period() -> None:
    timer = RatePacer(10.0)
    assert timer.due(0.0)
    timer.rate_hz = 60.0
    first = next(t for t in np.arange(0.001, 0.2, 0.001) if timer.due(float(t)))
    assert first <= 1 / 60 + 0.001  # the first 1-ms tick after one fast period


def test_invalid_rates_are_refused() -> None:
    with pytest.raises(ConfigError, match="positive"):
        RatePacer(0.0)
    with pytest.raises(ConfigError, match="max_lag_s"):
        RatePacer(10.0, max_lag_s=-1.0)


def test_a_sleeping_loop_waits_for_the_grid_and_carries_at_most_its_lag():
    pacer = RatePacer(10.0, max_lag_s=0.1)
    assert pacer.wait_s(5.0) == 0.0  # the first frame goes at once
    pacer.tick(5.0)
    assert pacer.wait_s(5.04) == pytest.approx(0.06)
    pacer.tick(5.13)  # 30 ms late: the next stays on the grid at 5.2
    assert pacer.wait_s(5.13) == pytest.approx(0.07)
    pacer.tick(5.6)  # 0.4 s late, more than max_lag_s: the grid restarts at 5.6
    assert pacer.wait_s(5.6) == pytest.approx(0.1)
