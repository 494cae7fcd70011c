#!/usr/bin/env python3
"""Remove the built and installed copies of Python modules whose source was deleted.

colcon's ament_python build copies every module of a package into
``build/<pkg>/build/lib/`` and installs it into ``install/<pkg>/lib/pythonX.Y/
site-packages/``; it never removes a copy whose source is gone.  A module
deleted (or renamed) in ``src/`` then still imports from the install, so a
test that should fail on a fresh clone passes here.  ``./bbh build`` runs this
before colcon: for every ament_python package of the workspace (a folder with
``package.xml`` and ``setup.py`` under ``src/``, and ``test/``) and every
Python package in it (a folder with ``__init__.py``), each ``*.py`` of the
built and installed copies that has no source file at the same relative path
is deleted, with its ``__pycache__`` entries (bytecode and numba caches).

Usage: prune_install.py WORKSPACE_ROOT
Prints one line per removed module.  Exit status 2 on a bad argument.
"""
from __future__ import annotations

import pathlib
import re
import sys


def package_name(package_dir: pathlib.Path) -> str:
    """The ``<name>`` of ``package_dir/package.xml``."""
    m = re.search(r'<name>\s*([^<\s]+)\s*</name>', (package_dir / 'package.xml').read_text())
    if m is None:
        raise ValueError(f'{package_dir / "package.xml"} has no <name>')
    return m.group(1)


def python_packages(workspace: pathlib.Path) -> list[tuple[str, pathlib.Path]]:
    """(colcon package name, source folder of one top-level Python package) pairs."""
    roots = sorted(p for p in (workspace / 'src').glob('*') if p.is_dir()) + [workspace / 'test']
    out = []
    for root in roots:
        if not ((root / 'package.xml').is_file() and (root / 'setup.py').is_file()):
            continue
        name = package_name(root)
        out += [(name, d) for d in sorted(root.iterdir()) if (d / '__init__.py').is_file()]
    return out


def copies(workspace: pathlib.Path, package: str, module_dir: str) -> list[pathlib.Path]:
    """The built and installed copies of the Python package ``module_dir`` of ``package``."""
    build = workspace / 'build' / package / 'build' / 'lib' / module_dir
    installed = (workspace / 'install' / package / 'lib').glob(f'python*/site-packages/{module_dir}')
    return [p for p in [build, *installed] if p.is_dir() and not p.is_symlink()]


def stale_modules(source: pathlib.Path, copy: pathlib.Path) -> list[pathlib.Path]:
    """``*.py`` files under ``copy`` whose path relative to it does not exist under ``source``."""
    return sorted(f for f in copy.rglob('*.py')
                  if '__pycache__' not in f.parts and not (source / f.relative_to(copy)).exists())


def remove(module: pathlib.Path) -> None:
    """Delete ``module`` and its ``__pycache__/<stem>.*`` files (bytecode, numba index and data)."""
    module.unlink()
    cache = module.parent / '__pycache__'
    if cache.is_dir():
        for f in cache.glob(f'{module.stem}.*'):
            f.unlink()


def prune(workspace: pathlib.Path) -> list[pathlib.Path]:
    """Remove every stale copy in ``workspace``; returns the removed files."""
    removed = []
    for package, source in python_packages(workspace):
        for copy in copies(workspace, package, source.name):
            for module in stale_modules(source, copy):
                remove(module)
                removed.append(module)
    return removed


def main(argv: list[str]) -> int:
    if len(argv) != 2 or not (pathlib.Path(argv[1]) / 'src').is_dir():
        print(f'usage: prune_install.py WORKSPACE_ROOT (got {argv[1:]!r}: needs a folder with src/)',
              file=sys.stderr)
        return 2
    workspace = pathlib.Path(argv[1]).resolve()
    for f in prune(workspace):
        print(f'prune_install: removed {f.relative_to(workspace)} (its source is gone)')
    return 0


if __name__ == '__main__':
    sys.exit(main(sys.argv))
