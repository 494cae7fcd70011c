"""Analysis of recorded runs (ROS-free): BBH1 bench stalls, friction and error-time integral."""
from bbh_core.analysis.bench import (
    BenchMetrics,
    Stall,
    analyse_bench,
    elastance_compliant_n_per_m5,
    error_time_integral_theory_m_s,
    holding_pressure_pa,
    valve_cx_m3_per_s,
)

__all__ = [
    'BenchMetrics',
    'Stall',
    'analyse_bench',
    'elastance_compliant_n_per_m5',
    'error_time_integral_theory_m_s',
    'holding_pressure_pa',
    'valve_cx_m3_per_s',
]
