"""The layered house: quad_sim below quad_bsmc, no import cycle, every import visible."""

import ast
import importlib
import os
import pkgutil
import subprocess
import sys


import quad_bsmc
import quad_sim

PACKAGES = (quad_sim, quad_bsmc)


def _modules():
    """Return {module name: source path} of every module of the two packages."""
    out = {}
    for pkg in PACKAGES:
        out[pkg.__name__] = pkg.__file__
        for info in pkgutil.walk_packages(pkg.__path__, pkg.__name__ + '.'):
            spec = importlib.util.find_spec(info.name)
            out[info.name] = spec.origin
    return out


def _imports(name, path):
    """Return the project modules a module imports, function-local imports included."""
    tree = ast.parse(open(path, encoding='utf-8').read(), path)
    pkg = name if path.endswith('__init__.py') else name.rsplit('.', 1)[0]
    found = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ''
            if node.level:
                parts = pkg.split('.')
                base = '.'.join(parts[:len(parts) - node.level + 1] + ([base] if base else []))
            found.add(base)
            found |= {f'{base}.{a.name}' for a in node.names}
    return found


def _graph():
    mods = _modules()
    return mods, {m: {i for i in _imports(m, p) if i in mods and i != m}
                  for m, p in mods.items()}


def test_quad_sim_imports_nothing_of_quad_bsmc():
    """No module of quad_sim names quad_bsmc in an import, at module level or in a
    function."""
    _, edges = _graph()
    bad = {m: sorted(i for i in deps if i.startswith('quad_bsmc'))
           for m, deps in edges.items() if m.startswith('quad_sim')}
    assert {m: d for m, d in bad.items() if d} == {}


def test_every_quad_sim_module_imports_with_quad_bsmc_blocked():
    """Import every quad_sim module in a fresh interpreter in which importing quad_bsmc
    fails."""
    mods = sorted(m for m in _modules() if m.startswith('quad_sim'))
    code = ('import sys\n'
            'class Block:\n'
            '    def find_spec(self, name, path=None, target=None):\n'
            '        if name == "quad_bsmc" or name.startswith("quad_bsmc."):\n'
            '            raise ImportError("quad_bsmc is blocked: " + name)\n'
            'sys.meta_path.insert(0, Block())\n'
            f'for m in {mods!r}:\n'
            '    __import__(m)\n'
            'print("ok", len(' + repr(mods) + '))\n')
    res = subprocess.run([sys.executable, '-P', '-c', code], capture_output=True, text=True,
                         timeout=300, env=dict(os.environ))
    assert res.returncode == 0, res.stderr[-3000:]
    assert res.stdout.strip() == f'ok {len(mods)}'


def _cycles(edges):
    """Return the strongly connected components with more than one module (Tarjan)."""
    index, low, stack, on, out = {}, {}, [], set(), []
    counter = [0]

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in sorted(edges[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))
    sys.setrecursionlimit(max(sys.getrecursionlimit(), 10000))
    for v in sorted(edges):
        if v not in index:
            visit(v)
    return out


def test_no_import_cycle():
    """The project's imports (function-local ones too) form no cycle; a package's
    __init__ importing its own modules is not a cycle of the code."""
    _, edges = _graph()
    edges = {m: {d for d in deps if not (d.startswith(m + '.') and m in sys.modules
                                          and hasattr(sys.modules[m], '__path__'))}
             for m, deps in edges.items()}
    assert _cycles(edges) == []


def test_the_walk_sees_function_local_imports():
    """The guard is not vacuous: a function-local import is an edge, and a cycle is found."""
    mods, edges = _graph()
    assert 'quad_sim.bag' in edges['quad_sim.apps.bag_play']   # imported inside open_bag()
    assert _cycles({'a': {'b'}, 'b': {'c'}, 'c': {'a'}, 'd': set()}) == [['a', 'b', 'c']]


MAX_MODULE_LINES = 700  # a module longer than this holds more than one concern (issue 10)


def test_no_module_is_a_big_room():
    """Every module of the two packages stays under MAX_MODULE_LINES lines."""
    sizes = {m: sum(1 for _ in open(p, encoding='utf-8')) for m, p in _modules().items()}
    assert {m: n for m, n in sizes.items() if n > MAX_MODULE_LINES} == {}
    assert max(sizes.values()) > 100   # the walk read the real modules
