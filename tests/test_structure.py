"""The package's shape, as bars: imports run one way and functions fit on a screen.

The import graph is read from the source with :mod:`ast` (every ``import`` statement, also the
ones inside functions, which is where a circle is usually hidden), not from ``sys.modules``: an
import that happens to be already loaded cannot mask an edge.
"""

from __future__ import annotations

import ast
import re
import textwrap
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src"

#: The layers, lowest first: ``sim`` <- ``envs`` <- ``agents``, ``planners`` <- ``evaluation``
#: <- ``cli``. A layer imports only from layers of a lower rank (and from itself); ``agents``
#: and ``planners`` share a rank, so neither imports the other. Modules outside these layers
#: (``errors``, ``workers``, ``bench``, ...) are held to the no-circle rule only.
LAYERS = {"sim": 0, "envs": 1, "agents": 2, "planners": 2, "evaluation": 3, "cli": 4}

#: Longest function, in lines from ``def`` to its last line.
MAX_FUNCTION_LINES = 120

#: The compiled kernels allowed to be longer: a numba kernel is one loop nest that a call of
#: more than a few arguments would slow down (see sim/kernels.py), so it is not split.
LONG_KERNELS = {
    ("deconav.sim.kernels", "_step_envs"),
    ("deconav.sim.kernels", "_reset_envs"),
    ("deconav.envs.lookahead", "action_survival"),
}


def _modules(src: Path) -> dict[str, Path]:
    """Dotted module name -> file, for every ``.py`` under ``src`` (packages by ``__init__``)."""
    out = {}
    for path in sorted(src.rglob("*.py")):
        parts = list(path.relative_to(src).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts.pop()
        out[".".join(parts)] = path
    return out


def import_graph(src: Path) -> dict[str, set[str]]:
    """Module -> the modules of the same source tree it imports (``from pkg import name``
    counts as importing ``pkg.name`` when that is a module, else ``pkg``)."""
    modules = _modules(src)

    def known(name: str) -> str | None:
        while name and name not in modules:
            name = name.rpartition(".")[0]
        return name or None

    graph: dict[str, set[str]] = {}
    for mod, path in modules.items():
        package = mod if path.name == "__init__.py" else mod.rpartition(".")[0]
        deps: set[str] = set()
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                if node.level:  # relative: from the package, up level - 1
                    base = package.split(".")[: len(package.split(".")) - node.level + 1]
                    stem = ".".join(base + ([node.module] if node.module else []))
                else:
                    stem = node.module or ""
                targets = [f"{stem}.{a.name}" for a in node.names]
            else:
                continue
            deps.update(t for t in map(known, targets) if t is not None)
        deps.discard(mod)
        graph[mod] = deps
    return graph


def import_circles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The groups of modules that import each other, round or through others (the strongly
    connected components of more than one module, by Tarjan's algorithm), sorted."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    circles = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        for w in graph.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            group = []
            while True:
                w = stack.pop()
                group.append(w)
                if w == v:
                    break
            if len(group) > 1:
                circles.append(sorted(group))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return sorted(circles)


def layer_violations(graph: dict[str, set[str]], root: str = "deconav") -> list[str]:
    """``"a -> b"`` for every import from a layer into one of the same or a higher rank."""

    def layer(mod: str) -> str | None:
        parts = mod.split(".")
        return parts[1] if len(parts) > 1 and parts[0] == root and parts[1] in LAYERS else None

    bad = []
    for mod, deps in sorted(graph.items()):
        here = layer(mod)
        for dep in sorted(deps):
            there = layer(dep)
            if here and there and here != there and LAYERS[there] >= LAYERS[here]:
                bad.append(f"{mod} -> {dep}")
    return bad


def long_functions(src: Path) -> list[tuple[str, str, int, bool]]:
    """``(module, qualified name, lines, compiled)`` of every function over the limit;
    compiled: decorated with numba's ``njit``/``jit``."""
    out = []
    for mod, path in _modules(src).items():
        tree = ast.parse(path.read_text(), str(path))

        def visit(node: ast.AST, prefix: str, mod: str = mod) -> None:
            for child in ast.iter_child_nodes(node):
                if isinstance(child, ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef):
                    name = f"{prefix}{child.name}"
                    if not isinstance(child, ast.ClassDef):
                        lines = child.end_lineno - child.lineno + 1
                        if lines > MAX_FUNCTION_LINES:
                            out.append((mod, name, lines, _compiled(child)))
                    visit(child, f"{name}.")

        visit(tree, "")
    return out


def _compiled(fn: ast.FunctionDef | ast.AsyncFunctionDef) -> bool:
    def name(d: ast.expr) -> str:
        d = d.func if isinstance(d, ast.Call) else d
        return d.attr if isinstance(d, ast.Attribute) else getattr(d, "id", "")

    return any(name(d) in ("njit", "jit") for d in fn.decorator_list)


# -- the bars --------------------------------------------------------------------------------


def test_no_import_circle_in_src():
    circles = import_circles(import_graph(SRC))
    assert circles == [], "modules importing each other: " + "; ".join(map(" <-> ".join, circles))


def test_imports_follow_the_layers():
    bad = layer_violations(import_graph(SRC))
    assert bad == [], "imports against the layers: " + "; ".join(bad)


def test_nothing_in_src_imports_the_cli_or_is_imported_by_errors():
    graph = import_graph(SRC)
    assert [m for m, deps in graph.items() if "deconav.cli" in deps] == []
    assert graph["deconav.errors"] == set()


def test_no_function_over_the_limit_but_the_named_kernels():
    over = [
        f"{mod}.{name} ({lines} lines)"
        for mod, name, lines, compiled in long_functions(SRC)
        if not (compiled and (mod, name) in LONG_KERNELS)
    ]
    assert over == [], f"over {MAX_FUNCTION_LINES} lines: " + "; ".join(over)


def test_the_named_kernels_are_compiled_functions_of_their_modules():
    """An exemption names a real numba kernel (a renamed or deleted one would leave it void)."""
    modules = _modules(SRC)
    for mod, name in LONG_KERNELS:
        tree = ast.parse(modules[mod].read_text())
        defs = [n for n in tree.body if isinstance(n, ast.FunctionDef) and n.name == name]
        assert len(defs) == 1 and _compiled(defs[0]), (mod, name)


# -- the checks themselves find what they are for -------------------------------------------


def _write(root: Path, files: dict[str, str]) -> Path:
    for rel, text in files.items():
        path = root / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(textwrap.dedent(text))
    return root


def test_the_graph_sees_relative_lazy_and_from_imports(tmp_path):
    src = _write(
        tmp_path,
        {
            "deconav/__init__.py": "",
            "deconav/sim/__init__.py": "from .kernels import step\n",
            "deconav/sim/kernels.py": "def step():\n    from deconav.envs import core\n",
            "deconav/envs/__init__.py": "",
            "deconav/envs/core.py": "import numpy\nfrom deconav.sim import kernels\n",
        },
    )
    graph = import_graph(src)
    assert graph["deconav.sim"] == {"deconav.sim.kernels"}
    assert graph["deconav.sim.kernels"] == {"deconav.envs.core"}  # inside a function
    assert graph["deconav.envs.core"] == {"deconav.sim.kernels"}  # numpy is not ours
    assert import_circles(graph) == [["deconav.envs.core", "deconav.sim.kernels"]]
    assert layer_violations(graph) == ["deconav.sim.kernels -> deconav.envs.core"]


@pytest.mark.parametrize(
    "importer, imported, allowed",
    [
        ("agents", "envs", True),
        ("evaluation", "planners", True),
        ("planners", "agents", False),  # siblings
        ("agents", "planners", False),
        ("envs", "evaluation", False),
        ("evaluation", "cli", False),
    ],
)
def test_the_layer_rule(importer, imported, allowed):
    graph = {f"deconav.{importer}.a": {f"deconav.{imported}.b"}, f"deconav.{imported}.b": set()}
    assert (layer_violations(graph) == []) == allowed


def test_the_length_check_counts_nested_functions_and_spares_only_kernels(tmp_path):
    def fn(name: str, lines: int) -> str:  # a function of exactly ``lines`` lines
        return f"def {name}():\n" + "    x = 1\n" * (lines - 1)

    limit = MAX_FUNCTION_LINES
    nested = fn("method", 2).replace("def method():", "def method(self):") + textwrap.indent(
        fn("inner", limit + 1), "    "
    )
    module = "\n".join(
        [
            "from numba import njit",
            "@njit(cache=True)",
            fn("kernel", limit + 1),
            "class C:",
            textwrap.indent(nested, "    "),
            fn("at_the_limit", limit),
        ]
    )
    src = _write(tmp_path, {"deconav/__init__.py": "", "deconav/m.py": module})
    found = {(name, lines, compiled) for _, name, lines, compiled in long_functions(src)}
    assert found == {
        ("kernel", limit + 1, True),
        ("C.method", limit + 3, False),
        ("C.method.inner", limit + 1, False),
    }


# -- kernel calls: arguments by name -----------------------------------------------------------


def _parameters(kernel) -> tuple[str, ...]:
    import inspect

    return tuple(inspect.signature(kernel.py_func).parameters)


def test_each_kernel_signature_matches_its_list_of_argument_names():
    """The callers build these kernels' long positional calls from the lists: a list that drifts
    from the signature would pass arrays of one type in each other's place without an error."""
    from deconav.envs import lookahead, observe
    from deconav.sim import kernels

    assert _parameters(kernels._step_envs) == ("lo", "hi", *kernels.STEP_ARGS)
    assert _parameters(kernels._reset_envs) == ("rows", "lo", "hi", *kernels.RESET_ARGS)
    assert _parameters(observe.observe) == observe.OBSERVE_ARGS
    assert _parameters(lookahead.action_survival) == lookahead.ACTION_SURVIVAL_ARGS
    for names in (kernels.STEP_ARGS, kernels.RESET_ARGS):
        assert len(set(names)) == len(names)


def test_kernel_args_orders_by_name_and_names_what_is_missing():
    from deconav.sim.kernels import kernel_args

    assert kernel_args(("b", "a"), {"a": 1, "b": 2, "c": 3}) == (2, 1)
    with pytest.raises(KeyError, match="dt"):
        kernel_args(("a", "dt"), {"a": 1})


# -- docs ----------------------------------------------------------------------------------------

ROOT = SRC.parent


def _quoted_results(text: str) -> set[str]:
    """Measured quantities in prose: a number or range with a unit (%, x, M, s) or a number
    of five or more digits, whitespace normalised."""
    text = " ".join(text.split())
    pattern = r"\d[\d,.]*(?:-\d[\d,.]*)?(?: ?%| M\b| s\b|x\b)|\d{1,3}(?:,\d{3})+"
    return set(re.findall(pattern, text))


def test_every_result_the_readme_quotes_is_on_the_benchmarks_page():
    readme = (ROOT / "README.md").read_text()
    results = readme[readme.index("## Models and results") : readme.index("## Layout")]
    page = " ".join((ROOT / "docs" / "benchmarks.md").read_text().split()).replace("**", "")
    quoted = _quoted_results(results)
    assert len(quoted) >= 10  # the section still quotes what it is about
    assert sorted(q for q in quoted if q not in page) == []


def test_the_benchmarks_page_stays_a_page():
    assert len((ROOT / "docs" / "benchmarks.md").read_text().splitlines()) < 300
