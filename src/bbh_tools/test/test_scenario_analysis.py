"""Turning recorded messages into per-period series: runs split at simulator resets."""
from types import SimpleNamespace as NS

import numpy as np

from bbh_tools.scenario_analysis import _last_per_period, last_run


def _msg(k: int, value: float):
    ns = k * 1_000_000
    return NS(header=NS(stamp=NS(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)),
              period_index=k, value=value)


def test_last_run_starts_after_the_last_reset_and_keeps_the_handshake():
    # period 0 three times (the start-up handshake), 1500 periods, a reset, 700 periods
    first = [_msg(0, 0.0)] * 3 + [_msg(k, 1.0) for k in range(1, 1500)]
    second = [_msg(0, 2.0)] * 2 + [_msg(k, 2.0) for k in range(1, 700)]
    messages = [(i, m) for i, m in enumerate(first + second)]
    run, runs = last_run(messages)
    assert runs == 2 and len(run) == len(second)
    assert all(m.value == 2.0 for _, m in run)
    per_period = _last_per_period(messages)
    # keyed by period alone, periods 700-1499 of the first run used to stay in the series
    assert sorted(per_period) == list(range(700))
    assert {m.value for m in per_period.values()} == {2.0}
    assert last_run(messages[:len(first)])[1] == 1
    assert last_run([]) == ([], 1)
    assert np.isclose(per_period[699].header.stamp.nanosec, 699e6)


def test_select_run_gives_each_run_and_names_a_missing_one():
    import pytest
    from bbh_tools.scenario_analysis import RunNotFoundError, select_run
    runs = [[_msg(0, r)] * 2 + [_msg(k, r) for k in range(1, n)]
            for r, n in ((1.0, 300), (2.0, 500), (3.0, 200))]
    messages = [(i, m) for i, m in enumerate(sum(runs, []))]
    for number, expected in enumerate(runs, start=1):
        got, total = select_run(messages, number)
        assert total == 3 and [m for _, m in got] == expected
    assert select_run(messages, None)[0] == select_run(messages, 3)[0]
    assert sorted(_last_per_period(messages, 2)) == list(range(500))
    assert {m.value for m in _last_per_period(messages, 1).values()} == {1.0}
    for bad in (0, 4):
        with pytest.raises(RunNotFoundError, match=f'run {bad}: the recording holds 3 run'):
            select_run(messages, bad)
