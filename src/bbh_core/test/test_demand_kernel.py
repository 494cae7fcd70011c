"""control.demand.demand_value (the compiled demand of HopperLoop's batches) against
Demand.__call__, bit for bit (the engaged sine excitation: test_controllers_bbh2.py)."""
import numpy as np
import pytest

from bbh_core.control.demand import Demand, demand_value

T_S = np.arange(0, 14000) * 1e-3          # 1 kHz periods, as the loop passes them


@pytest.mark.parametrize('demand', [
    Demand('constant', 0.001, 0.0, 0.5, 5.0, 10.0, 0.0),
    Demand('square', 0.0, 2e-3, 0.5, 5.0, 10.0, 2.0),        # bbh2_square_wave
    Demand('square', -1e-3, 1.5e-3, 3.0, 5.0, 10.0, 0.25),
    Demand('sine', 0.5e-3, 2e-3, 2.0, 5.0, 10.0, 1.5),
    Demand('chirp', 0.0, 1e-3, 0.5, 5.0, 10.0, 1.0),          # past its 10 s sweep at the end
])
def test_the_compiled_demand_is_the_demand(demand):
    prm = demand.parameters()
    got = np.array([demand_value(prm, t) for t in T_S])
    want = np.array([demand(t) for t in T_S])
    assert np.array_equal(got, want)
    assert got[0] == demand.offset_m                           # held before start_s
    if demand.kind == 'square':
        assert set(np.round(got[T_S >= demand.start_s] - demand.offset_m, 9)) == {
            round(demand.amplitude_m, 9), round(-demand.amplitude_m, 9)}

