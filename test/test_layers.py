"""The package's layering (docs/ARCHITECTURE.md): every import points down, no circles.

Imports are read with ``ast`` from every module of ``adf_vio``, including those inside
functions (the lazy imports of the CLI and the node) and under ``TYPE_CHECKING``.
"""

from __future__ import annotations

import ast
from pathlib import Path

from conftest import REPO

#: Layer of each subpackage (and top-level module): a module imports only its own package
#: and lower layers. ``''`` is the package root ``adf_vio/__init__.py``.
LAYERS: dict[str, int] = {
    '': 0,
    'errors': 0,
    'threads': 0,
    'io': 1,
    'gaussian': 1,
    'sim': 2,
    'geometry': 2,
    'vio': 3,
    'run': 4,
    'eval': 4,
    'experiments': 5,
    'benchmarks': 5,
    'ros': 5,
    'commands': 6,
    'cli': 6,
}

Graph = dict[str, set[str]]


def module_name(root: Path, path: Path) -> str:
    parts = list(path.relative_to(root.parent).with_suffix('').parts)
    if parts[-1] == '__init__':
        parts.pop()
    return '.'.join(parts)


def import_graph(root: Path) -> Graph:
    """Module -> the package's modules it imports (``from pkg import sub`` names ``pkg.sub``)."""
    top = root.name
    modules = {module_name(root, p): p for p in sorted(root.rglob('*.py'))}
    graph: Graph = {}
    for name, path in modules.items():
        package = name if path.name == '__init__.py' else name.rpartition('.')[0]
        deps: set[str] = set()
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                deps.update(a.name for a in node.names if a.name.split('.')[0] == top)
            elif isinstance(node, ast.ImportFrom):
                if node.level:  # relative: from . import x / from ..io import y
                    base = package.split('.')[: len(package.split('.')) - node.level + 1]
                    target = '.'.join(base + ([node.module] if node.module else []))
                else:
                    target = node.module or ''
                if target.split('.')[0] != top:
                    continue
                deps.add(target)
                deps.update(f'{target}.{a.name}' for a in node.names)
        graph[name] = {d for d in deps if d in modules and d != name}
    return graph


def layer_of(module: str) -> str:
    parts = module.split('.')
    return parts[1] if len(parts) > 1 else ''


def upward_imports(graph: Graph) -> list[str]:
    """Imports that leave the module's package for one not in a lower layer."""
    bad = []
    for module, deps in sorted(graph.items()):
        own = layer_of(module)
        for dep in sorted(deps):
            other = layer_of(dep)
            if other != own and LAYERS[other] >= LAYERS[own]:
                bad.append(
                    f'{module} ({own}, layer {LAYERS[own]}) imports {dep} (layer {LAYERS[other]})'
                )
    return bad


def cycles(graph: Graph) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph.get(v, ())):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return found


GRAPH = import_graph(REPO / 'adf_vio')


def test_the_graph_sees_top_level_function_level_and_from_package_imports() -> None:
    # The checks below are only as good as the parser: these edges exist in the code.
    assert 'adf_vio.io.types' in GRAPH['adf_vio.vio.estimator']  # module level
    assert 'adf_vio.vio.estimator' in GRAPH['adf_vio.ros.node']  # inside a method
    assert 'adf_vio.ros.convert' in GRAPH['adf_vio.ros.node']  # from adf_vio.ros import convert
    assert 'adf_vio.io' in GRAPH['adf_vio.commands.run']  # from adf_vio.io import open_dataset
    assert len(GRAPH) > 60


def test_every_subpackage_has_a_layer() -> None:
    assert {layer_of(m) for m in GRAPH} <= set(LAYERS), 'place the new package in LAYERS'


def test_every_import_points_down() -> None:
    assert upward_imports(GRAPH) == []


def test_no_modules_import_each_other_directly_or_round_a_circle() -> None:
    assert cycles(GRAPH) == []


def test_the_checks_catch_an_upward_import_and_a_circle(tmp_path: Path) -> None:
    pkg = tmp_path / 'adf_vio'
    for sub in ('io', 'vio'):
        (pkg / sub).mkdir(parents=True)
        (pkg / sub / '__init__.py').write_text('')
    (pkg / '__init__.py').write_text('')
    (pkg / 'io' / 'a.py').write_text('def f():\n    from adf_vio.vio import b\n')
    (pkg / 'io' / 'c.py').write_text('from . import d\n')
    (pkg / 'io' / 'd.py').write_text('import adf_vio.io.c\n')
    (pkg / 'vio' / 'b.py').write_text('from adf_vio.io import a\n')
    graph = import_graph(pkg)
    assert upward_imports(graph) == [
        'adf_vio.io.a (io, layer 1) imports adf_vio.vio (layer 3)',
        'adf_vio.io.a (io, layer 1) imports adf_vio.vio.b (layer 3)',
    ]
    assert cycles(graph) == [['adf_vio.io.a', 'adf_vio.vio.b'], ['adf_vio.io.c', 'adf_vio.io.d']]


def test_no_function_is_longer_than_a_hundred_lines() -> None:
    long = []
    for path in sorted((REPO / 'adf_vio').rglob('*.py')):
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                n = (node.end_lineno or node.lineno) - node.lineno + 1
                if n > 100:
                    long.append(f'{path.relative_to(REPO)}:{node.lineno} {node.name} ({n} lines)')
    assert long == []


def test_the_model_starts_no_threads_or_processes() -> None:
    # adf_vio/vio is fed one item at a time; threads and processes belong to adf_vio/run
    banned = {'threading', 'multiprocessing', 'concurrent', 'queue', '_thread'}
    found = []
    for path in sorted((REPO / 'adf_vio' / 'vio').glob('*.py')):
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            names = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and not node.level:
                names = [node.module or '']
            found += [f'{path.name}: {n}' for n in names if n.split('.')[0] in banned]
    assert found == []
