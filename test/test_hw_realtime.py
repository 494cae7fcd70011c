"""Real-time mode (sim paced to wall clock, lock_step false): bbh_hw reports loop jitter.

Only the reporting is checked here (no wall-clock assertion): the figures exist
in /diagnostics, are ordered p50 <= p99 <= max, and account for the periods.
The 60 s benchmark itself is ``python -m bbh_tools.rt_jitter``.
"""
from conftest import BBH1, INSTALL

DOMAIN = 115


def test_realtime_run_reports_jitter_percentiles_and_overruns(tmp_path):
    from bbh_tools.rt_jitter import format_report, run_rt_jitter
    r = run_rt_jitter(INSTALL, BBH1, tmp_path, DOMAIN, duration_s=3.0)
    assert r['samples'] > 100
    assert 0.0 <= r['jitter_p50_s'] <= r['jitter_p99_s'] <= r['jitter_max_s']
    assert r['period_mean_s'] > 0.0
    assert r['overruns'] >= 0 and r['missed_samples'] >= 0
    assert 'p99' in format_report(r) and str(r['overruns']) in format_report(r)
