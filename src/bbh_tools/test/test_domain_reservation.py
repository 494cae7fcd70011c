"""A ROS domain per graph run (bbh_tools.graph.reserve_domain): two lock-step graphs on one
domain would answer each other's periods, so a second ``./bbh run`` must not join one."""
import os
import subprocess
import sys

import pytest

from bbh_tools.graph import (AUTO_DOMAINS, DomainBusyError, GraphError, reserve_domain)


def test_automatic_domains_are_distinct_while_held_and_free_again_after(tmp_path):
    first = reserve_domain(None, tmp_path)
    second = reserve_domain(None, tmp_path)
    assert (first.domain_id, second.domain_id) == (AUTO_DOMAINS[0], AUTO_DOMAINS[1])
    first.release()
    with reserve_domain(None, tmp_path) as again:
        assert again.domain_id == AUTO_DOMAINS[0]
    second.release()


def test_a_requested_domain_in_use_is_an_error_naming_its_holder(tmp_path):
    with reserve_domain(77, tmp_path) as held:
        assert held.domain_id == 77
        with pytest.raises(DomainBusyError, match=rf'ROS domain 77 is in use .*pid {os.getpid()}'):
            reserve_domain(77, tmp_path)
    assert reserve_domain(77, tmp_path).domain_id == 77          # released by the with block


def test_a_holder_that_dies_frees_its_domain(tmp_path):
    """Another process holds 60 until it is killed; the kernel drops the flock with it."""
    code = ('import sys, time, pathlib; from bbh_tools.graph import reserve_domain; '
            f'r = reserve_domain(60, pathlib.Path({str(tmp_path)!r})); print("held", flush=True); '
            'time.sleep(60)')
    holder = subprocess.Popen([sys.executable, '-c', code], stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == 'held'
        with pytest.raises(DomainBusyError, match=f'pid {holder.pid}'):
            reserve_domain(60, tmp_path)
    finally:
        holder.kill()
        holder.wait()
    assert reserve_domain(60, tmp_path).domain_id == 60


def test_every_automatic_domain_taken_and_a_bad_domain_are_errors(tmp_path):
    held = [reserve_domain(None, tmp_path) for _ in AUTO_DOMAINS]
    with pytest.raises(DomainBusyError, match='set ROS_DOMAIN_ID'):
        reserve_domain(None, tmp_path)
    for r in held:
        r.release()
    with pytest.raises(GraphError, match='ROS_DOMAIN_ID 300 is outside'):
        reserve_domain(300, tmp_path)


@pytest.mark.parametrize('env, expected', [({}, None), ({'ROS_DOMAIN_ID': '42',
                                                        'BBH_DOMAIN_CHOSEN': 'auto'}, None),
                                           ({'ROS_DOMAIN_ID': '77'}, 77)])
def test_the_runner_takes_the_users_domain_or_chooses_one(monkeypatch, env, expected):
    from bbh_tools import scenario_runner
    for k in ('ROS_DOMAIN_ID', 'BBH_DOMAIN_CHOSEN'):
        monkeypatch.delenv(k, raising=False)
    for k, v in env.items():
        monkeypatch.setenv(k, v)
    assert scenario_runner._requested_domain() == expected


def test_a_non_integer_domain_is_named(monkeypatch):
    from bbh_tools import scenario_runner
    monkeypatch.delenv('BBH_DOMAIN_CHOSEN', raising=False)
    monkeypatch.setenv('ROS_DOMAIN_ID', 'seven')
    with pytest.raises(GraphError, match="'seven'"):
        scenario_runner._requested_domain()
