"""tools/prune_install.py (run by ``./bbh build`` before colcon): the built and installed
copies of a deleted module go, with their bytecode and numba caches; nothing else does."""
import importlib.util

import pytest

from conftest import REPO


@pytest.fixture(scope='module')
def tool():
    spec = importlib.util.spec_from_file_location('prune_install', REPO / 'tools' / 'prune_install.py')
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _write(path, text=''):
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)
    return path


def _workspace(tmp_path):
    """A package ``demo_pkg`` whose source has a.py and sub/kept.py; its copies also hold
    b.py and sub/gone.py (deleted from the source), with bytecode and a numba cache."""
    ws = tmp_path / 'ws'
    pkg = ws / 'src' / 'demo_pkg'
    _write(pkg / 'package.xml', '<package format="3">\n  <name>demo_pkg</name>\n</package>\n')
    _write(pkg / 'setup.py')
    for rel in ('__init__.py', 'a.py', 'sub/__init__.py', 'sub/kept.py'):
        _write(pkg / 'demo_pkg' / rel)
    _write(ws / 'test' / 'package.xml', '<package><name>demo_tests</name></package>')
    _write(ws / 'test' / 'setup.py')
    _write(ws / 'test' / 'demo_tests' / '__init__.py')
    _write(ws / 'test' / 'test_x.py')
    copies = [ws / 'build' / 'demo_pkg' / 'build' / 'lib' / 'demo_pkg',
              ws / 'install' / 'demo_pkg' / 'lib' / 'python3.11' / 'site-packages' / 'demo_pkg']
    for c in copies:
        for rel in ('__init__.py', 'a.py', 'b.py', 'sub/__init__.py', 'sub/kept.py', 'sub/gone.py',
                    '__pycache__/a.cpython-311.pyc', '__pycache__/b.cpython-311.pyc',
                    '__pycache__/b.kernel-12.py311.nbi', '__pycache__/b.kernel-12.py311.1.nbc',
                    'sub/__pycache__/gone.cpython-311.pyc', 'data.yaml'):
            _write(c / rel)
    return ws, copies


def test_the_workspace_packages_are_found(tool):
    found = tool.python_packages(REPO)
    assert ('bbh_core', REPO / 'src' / 'bbh_core' / 'bbh_core') in found
    assert ('bbh_system_tests', REPO / 'test' / 'bbh_system_tests') in found
    assert not any(name == 'bbh_msgs' for name, _ in found)     # ament_cmake: no setup.py


def test_deleted_modules_and_their_caches_are_removed_and_nothing_else(tool, tmp_path):
    ws, copies = _workspace(tmp_path)
    removed = tool.prune(ws)
    assert sorted(str(f.relative_to(c)) for c in copies for f in removed
                  if c in f.parents) == ['b.py', 'b.py', 'sub/gone.py', 'sub/gone.py']
    for c in copies:
        left = sorted(str(f.relative_to(c)) for f in c.rglob('*') if f.is_file())
        assert left == ['__init__.py', '__pycache__/a.cpython-311.pyc', 'a.py', 'data.yaml',
                        'sub/__init__.py', 'sub/kept.py']
    assert tool.prune(ws) == []                                  # idempotent


def test_the_command_reports_and_rejects_a_bad_root(tool, tmp_path, capsys):
    ws, _ = _workspace(tmp_path)
    assert tool.main(['prune_install.py', str(ws)]) == 0
    out = capsys.readouterr().out
    assert 'build/demo_pkg/build/lib/demo_pkg/b.py' in out and out.count('removed') == 4
    assert tool.main(['prune_install.py', str(tmp_path / 'nowhere')]) == 2
    assert 'nowhere' in capsys.readouterr().err


def test_a_package_xml_without_a_name_is_named_in_the_error(tool, tmp_path):
    ws, _ = _workspace(tmp_path)
    (ws / 'src' / 'demo_pkg' / 'package.xml').write_text('<package/>')
    with pytest.raises(ValueError, match='demo_pkg/package.xml'):
        tool.prune(ws)
