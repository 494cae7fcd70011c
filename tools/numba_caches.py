#!/usr/bin/env python3
"""Drop the numba caches of bbh_core that a source change made stale, and only those.

numba checks a cached kernel against the file of the function it compiled,
not against the files of the kernels it calls or inlines (the estimator calls
``estimation.contact``, ``robots`` inlines ``mechanics``).  A kernel cached
before such a callee changed would run the old callee.  So each module's
caches are kept only while the module and every bbh_core module it imports,
directly or through others, are unchanged: the sha256 of that import closure
is stored per module in STATE, and a module whose closure changed loses its
``__pycache__/<module>.*.nbi`` / ``.nbc`` files in the installed package.

The import graph is read from the source (``ast``), counting every
``import`` / ``from ... import`` of bbh_core anywhere in a module, the parent
packages of every imported module, and names imported from a package that are
its submodules: a module that may reach a changed one is always invalidated.

Usage: numba_caches.py SOURCE_PACKAGE_DIR INSTALLED_PACKAGE_DIR STATE_FILE
Prints how many modules' caches it dropped.  Exit status 2 on bad arguments.
"""
from __future__ import annotations

import ast
import hashlib
import json
import pathlib
import sys


def module_files(src: pathlib.Path) -> dict[str, pathlib.Path]:
    """Dotted module name -> source file, for the package at ``src``."""
    root = src.name
    out = {}
    for f in sorted(src.rglob('*.py')):
        rel = f.relative_to(src).with_suffix('')
        parts = [root, *rel.parts]
        if parts[-1] == '__init__':
            parts = parts[:-1]
        out['.'.join(parts)] = f
    return out


def _is_package(files: dict[str, pathlib.Path], name: str) -> bool:
    return name in files and files[name].name == '__init__.py'


def direct_imports(name: str, path: pathlib.Path, files: dict[str, pathlib.Path]) -> set[str]:
    """The package's modules that ``name`` (at ``path``) imports, with their parent packages."""
    package = name if _is_package(files, name) else name.rpartition('.')[0]
    found = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        targets = []
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split('.')
                base = base[:len(base) - (node.level - 1)]
                mod = '.'.join(base + ([node.module] if node.module else []))
            else:
                mod = node.module or ''
            targets = [mod] + [f'{mod}.{a.name}' for a in node.names]
        for t in targets:
            parts = t.split('.')
            for i in range(1, len(parts) + 1):        # the module and its parent packages
                cand = '.'.join(parts[:i])
                if cand in files and cand != name:
                    found.add(cand)
    return found


def closure_hashes(files: dict[str, pathlib.Path]) -> dict[str, str]:
    """Module -> sha256 of its own source and those of everything it imports transitively."""
    deps = {m: direct_imports(m, f, files) for m, f in files.items()}
    text = {m: f.read_bytes() for m, f in files.items()}
    out = {}
    for m in files:
        seen, todo = {m}, [m]
        while todo:
            for d in deps[todo.pop()]:
                if d not in seen:
                    seen.add(d)
                    todo.append(d)
        h = hashlib.sha256()
        for d in sorted(seen):
            h.update(d.encode() + b'\0' + text[d] + b'\0')
        out[m] = h.hexdigest()
    return out


def cache_files(installed: pathlib.Path, module: str) -> list[pathlib.Path]:
    """The numba cache files of ``module`` in the installed package at ``installed``."""
    parts = module.split('.')[1:]
    if not parts:
        return []
    cache_dir = installed.joinpath(*parts[:-1], '__pycache__')
    if not cache_dir.is_dir():
        return []
    return [p for p in cache_dir.iterdir()
            if p.name.startswith(parts[-1] + '.') and p.suffix in ('.nbi', '.nbc')]


def main(argv: list[str]) -> int:
    if len(argv) != 3:
        print(__doc__.strip().splitlines()[-2], file=sys.stderr)
        return 2
    src, installed, state_file = (pathlib.Path(a) for a in argv)
    if not (src / '__init__.py').is_file():
        print(f'numba_caches: {src} is not a package directory', file=sys.stderr)
        return 2
    files = module_files(src)
    new = closure_hashes(files)
    try:
        old = json.loads(state_file.read_text())
    except (OSError, ValueError):
        old = {}                                   # no (readable) state: every cache is suspect
    dropped = 0
    for m, h in new.items():
        if old.get(m) != h and installed.is_dir():
            stale = cache_files(installed, m)
            for p in stale:
                p.unlink()
            dropped += bool(stale)
    state_file.parent.mkdir(parents=True, exist_ok=True)
    state_file.write_text(json.dumps(new, indent=0, sort_keys=True))
    print(f'numba caches: {dropped} module(s) recompile on next use')
    return 0


if __name__ == '__main__':
    sys.exit(main(sys.argv[1:]))
