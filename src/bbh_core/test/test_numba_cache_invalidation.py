"""tools/numba_caches.py (run by ``./bbh build``): a source change drops exactly the numba
caches whose kernels may reach it through bbh_core imports."""
import importlib.util
import shutil

import pytest

from conftest import REPO

SRC = REPO / 'src' / 'bbh_core' / 'bbh_core'


@pytest.fixture(scope='module')
def tool():
    spec = importlib.util.spec_from_file_location('numba_caches', REPO / 'tools' / 'numba_caches.py')
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_import_graph_sees_the_kernels_callees(tool):
    files = tool.module_files(SRC)
    deps = {m: tool.direct_imports(m, f, files) for m, f in files.items()}
    assert 'bbh_core.mechanics' in deps['bbh_core.robots']            # robots inlines mechanics
    assert 'bbh_core.hydraulics' in deps['bbh_core.robots']
    assert 'bbh_core.estimation.contact' in deps['bbh_core.estimation.estimator']
    assert 'bbh_core._jit' in deps['bbh_core.estimation.contact']     # from .._jit import njit
    assert 'bbh_core' not in deps['bbh_core'] and 'bbh_core.robots' not in deps['bbh_core.robots']


def test_a_change_drops_its_importers_caches_and_no_others(tool, tmp_path, capsys):
    src = tmp_path / 'src' / 'bbh_core'
    shutil.copytree(SRC, src, ignore=shutil.ignore_patterns('__pycache__'))
    installed = tmp_path / 'install' / 'bbh_core'
    caches = {m: installed.joinpath(*m.split('.')[1:-1], '__pycache__',
                                    f'{m.rsplit(".", 1)[1]}.kernel-1.py311.nbi')
              for m in ('bbh_core.robots', 'bbh_core.mechanics', 'bbh_core.hydraulics',
                        'bbh_core.estimation.contact', 'bbh_core.analysis.bench')}

    def make_caches():
        for p in caches.values():
            p.parent.mkdir(parents=True, exist_ok=True)
            p.write_text('cache')

    state = tmp_path / 'install' / 'state.json'
    make_caches()
    assert tool.main([str(src), str(installed), str(state)]) == 0     # no state: all dropped
    assert not any(p.exists() for p in caches.values())
    make_caches()
    assert tool.main([str(src), str(installed), str(state)]) == 0     # nothing changed
    assert all(p.exists() for p in caches.values())
    mech = src / 'mechanics.py'
    mech.write_text(mech.read_text() + '\n# edited\n')
    assert tool.main([str(src), str(installed), str(state)]) == 0
    gone = {m for m, p in caches.items() if not p.exists()}
    assert {'bbh_core.robots', 'bbh_core.mechanics'} <= gone          # the callee and its caller
    assert 'bbh_core.hydraulics' not in gone and 'bbh_core.analysis.bench' not in gone
    assert 'bbh_core.estimation.contact' not in gone
    assert gone == {'bbh_core.robots', 'bbh_core.mechanics'}
    assert capsys.readouterr().out.splitlines()[-1] == 'numba caches: 2 module(s) recompile on next use'


def test_bad_arguments_exit_2(tool, tmp_path):
    assert tool.main([]) == 2
    assert tool.main([str(tmp_path), str(tmp_path), str(tmp_path / 's')]) == 2
