"""The package's import graph: no cycles between files, and no module imports from a layer
above its own (docs/CONVENTIONS.md). Imports inside functions count: they are dependencies too."""
import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = ('aioc_ros', 'msg_adapters')
# Lower rank: lower layer. A module may import from its own layer or any layer below.
RANK = {'core': 0, 'msg_adapters': 0, 'tasks': 1, 'baselines': 2, 'data': 2, 'online': 3,
        'nodes': 4, 'experiments': 5}


def _modules() -> dict:
    """Dotted module name -> (file, is a package's __init__)."""
    out = {}
    for base in PACKAGES:
        for path in (ROOT / base).rglob('*.py'):
            parts = list(path.relative_to(ROOT).with_suffix('').parts)
            package = parts[-1] == '__init__'
            out['.'.join(parts[:-1] if package else parts)] = (path, package)
    return out


def _target(module: str, package: bool, level: int, name) -> str:
    if level == 0:
        return name
    base = module.split('.')[:None if package else -1]
    base = base[:len(base) - (level - 1)]
    return '.'.join(base + ([name] if name else []))


def import_graph() -> dict:
    """Module -> the modules of ours it imports (``from a import b`` names a.b when b is a
    module, else a)."""
    modules = _modules()
    graph = {}
    for module, (path, package) in modules.items():
        out = set()
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                out.update(a.name for a in node.names)
            elif isinstance(node, ast.ImportFrom):
                target = _target(module, package, node.level, node.module)
                for a in node.names:
                    sub = f'{target}.{a.name}'
                    out.add(sub if sub in modules else target)
        graph[module] = {m for m in out if m in modules and m != module}
    return graph


def cycles(graph: dict) -> list:
    """The strongly connected components of more than one module (Tarjan, iterative)."""
    index, low, stack, on, found = {}, {}, [], set(), []
    for root in graph:
        if root in index:
            continue
        work = [(root, iter(sorted(graph[root])))]
        index[root] = low[root] = len(index)
        stack.append(root)
        on.add(root)
        while work:
            v, it = work[-1]
            for w in it:
                if w not in index:
                    index[w] = low[w] = len(index)
                    stack.append(w)
                    on.add(w)
                    work.append((w, iter(sorted(graph[w]))))
                    break
                if w in on:
                    low[v] = min(low[v], index[w])
            else:
                work.pop()
                if work:
                    low[work[-1][0]] = min(low[work[-1][0]], low[v])
                if low[v] == index[v]:
                    comp = []
                    while True:
                        w = stack.pop()
                        on.discard(w)
                        comp.append(w)
                        if w == v:
                            break
                    if len(comp) > 1:
                        found.append(sorted(comp))
    return found


def layer(module: str) -> str:
    parts = module.split('.')
    return parts[1] if parts[0] == 'aioc_ros' and len(parts) > 1 else parts[0]


def test_cycle_finder_finds_a_cycle():
    assert cycles({'a': {'b'}, 'b': {'c'}, 'c': {'a'}, 'd': {'a'}}) == [['a', 'b', 'c']]
    assert cycles({'a': {'b'}, 'b': set()}) == []


def test_graph_sees_relative_and_function_level_imports():
    graph = import_graph()
    # online/update_process.py imports the core's fit inside a function, and the camera's
    # task module imports its model relatively.
    assert 'aioc_ros.core.learn_lp' in graph['aioc_ros.online.update_process']
    assert 'aioc_ros.tasks.camera.model' in graph['aioc_ros.tasks.camera.task']


def test_no_import_cycles():
    assert cycles(import_graph()) == []


def test_no_module_imports_from_a_layer_above_its_own():
    graph = import_graph()
    upward = sorted(f'{a} -> {b}' for a, targets in graph.items() for b in targets
                    if layer(a) in RANK and layer(b) in RANK and RANK[layer(b)] > RANK[layer(a)])
    assert upward == []


def test_every_module_is_in_a_layer():
    unplaced = {layer(m) for m in import_graph()} - set(RANK) - {'aioc_ros', '__init__'}
    assert unplaced == set()


def test_every_import_of_ours_names_a_module_of_ours():
    """An import of the package that names no file of it (a module moved, its relative
    imports left behind) fails only when the code path runs; here, at once."""
    modules = _modules()
    missing = []
    for module, (path, package) in modules.items():
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.ImportFrom):
                target = _target(module, package, node.level, node.module)
                names = [target]
            elif isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            else:
                continue
            for name in names:
                if name.split('.')[0] in PACKAGES and name not in modules:
                    missing.append(f'{module}: {name}')
    assert missing == []
