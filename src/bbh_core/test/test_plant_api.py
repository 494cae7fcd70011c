"""make_plant picks the plant from the rig in the params file; link_segments draws the bench leg."""
import dataclasses

import numpy as np
import pytest

from bbh_core.plant import BenchLegPlant, make_plant


def test_make_plant_follows_the_rig_not_the_robot_name(bbh1):
    assert isinstance(make_plant(bbh1), BenchLegPlant)
    renamed = dataclasses.replace(bbh1, name='some_other_robot')
    assert isinstance(make_plant(renamed), BenchLegPlant)


def test_make_plant_names_a_rig_without_a_plant(bbh1):
    odd = dataclasses.replace(bbh1, rig=dataclasses.replace(bbh1.rig, kind='no_such_rig'))
    with pytest.raises(ValueError, match="'no_such_rig'.*robot.rig.*bench_leg"):
        make_plant(odd)


def test_bench_leg_segments_move_with_the_piston(bbh1):
    plant = make_plant(bbh1)
    stroke = bbh1.actuators[0].stroke_m
    before = {name: (a, b) for name, a, b in plant.link_segments()}
    assert set(before) == {'leg_cylinder', 'leg_rod', 'leg_foot'}
    assert before['leg_cylinder'] == ((0.0, 0.0), (0.0, -stroke))       # fixed to the body
    for _ in range(100):                     # open the valve: the leg extends (+ = down)
        plant.step_period(np.array([8.0]))
    y = plant.snapshot().piston_position_m[0]
    assert y > 1e-4
    after = {name: (a, b) for name, a, b in plant.link_segments()}
    assert after['leg_cylinder'] == before['leg_cylinder']
    (_, rod_top), (_, rod_end) = after['leg_rod']
    assert rod_top == pytest.approx(-0.5 * stroke - y)                 # piston inside the barrel
    assert rod_top - rod_end == pytest.approx(stroke)
    assert after['leg_foot'][0][1] == after['leg_foot'][1][1] == pytest.approx(rod_end)
    assert before['leg_foot'][0][1] - after['leg_foot'][0][1] == pytest.approx(y)
