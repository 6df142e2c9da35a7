"""Package layout rules, checked on the import statements (ast, nothing is imported):

* ``autopilot/`` never imports ``sitl`` (the flight stack does not know it is simulated);
* the simulator core (``sitl/{airframe,dynamics,sensors,environment,lockstep,battery,world}.py``) imports from
  the autopilot only ``autopilot.messages`` (the hardware interface), ``autopilot.frames`` and
  ``autopilot.constants`` (one geodesy, one gravity) and ``autopilot.airframe_file``: the airframe file is
  the vehicle's hardware description, read by the simulator and by the flight stack alike (as PX4's airframe
  files are shared by its SITL and its firmware), so it has one parser, on the autopilot side;
* ``gcs_scripts/`` talks MAVLink only: no ``sitl`` except ``sitl.world`` (the shared world file) and no
  ``autopilot`` except ``autopilot.frames`` and ``autopilot.constants`` (pure conversions and constants, so a
  planned waypoint is converted exactly as the vehicle converts it);
* ``autopilot/params.py`` (``ParamDef``, ``ParamStore``) is the bottom floor: it imports nothing of the project
  (the composed flight stack's table is ``autopilot/param_table.py``, which imports the modules that declare
  ``PARAMS``);
* the import graph of ``autopilot/`` has no cycle (function-level imports included);
* nothing under ``autopilot/`` except ``autopilot/shell/``, ``autopilot/tools/`` and process entry points
  (``__main__.py``) imports socket, threading,
  time, random or zenoh (the stack is pure: time comes in as an argument, randomness is injected).
"""
from __future__ import annotations

import ast
import os

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
SITL_CORE = ("airframe", "dynamics", "sensors", "environment", "lockstep", "battery", "world", "plant_kernel",
             "plant_step", "plant_jit", "turbulence", "dynamics_views", "sim_config", "sensor_imu", "sim_physics",
             "sensors_aux")
IMPURE = {"socket", "threading", "time", "random", "zenoh"}


def _py_files(sub):
    base = os.path.join(ROOT, sub)
    for dirpath, dirnames, filenames in os.walk(base):
        dirnames[:] = [d for d in dirnames if d not in ("__pycache__", ".venv")]
        for f in sorted(filenames):
            if f.endswith(".py"):
                yield os.path.join(dirpath, f)


def _package_of(path):
    rel = os.path.relpath(path, ROOT)[:-3].split(os.sep)
    if rel[-1] == "__init__":
        rel = rel[:-1]
    return rel


def imports(path):
    """Absolute module names imported by a file (relative imports resolved against its package)."""
    with open(path, encoding="utf-8") as f:
        tree = ast.parse(f.read(), filename=path)
    pkg = _package_of(path)
    if not path.endswith("__init__.py"):
        pkg = pkg[:-1]
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [(a.name, node.lineno) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = pkg[:len(pkg) - node.level + 1] if node.level > 1 else pkg
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            out.append((mod, node.lineno))
            # "from autopilot import frames" imports autopilot.frames
            for a in node.names:
                out.append((f"{mod}.{a.name}", node.lineno))
    return out


def _rel(path):
    return os.path.relpath(path, ROOT)


def _top(mod):
    return mod.split(".")[0]


def test_rules_see_files():
    assert len(list(_py_files("autopilot"))) > 5 and len(list(_py_files("sitl"))) > 5


def test_autopilot_never_imports_sitl():
    bad = [f"{_rel(p)}:{ln} imports {m}" for p in _py_files("autopilot") for m, ln in imports(p) if _top(m) == "sitl"]
    assert not bad, "\n".join(bad)


SITL_CORE_MAY_IMPORT = ("autopilot.messages", "autopilot.frames", "autopilot.constants", "autopilot.airframe_file")
GCS_MAY_IMPORT = ("autopilot.frames", "autopilot.constants")


def _allowed(mod, allowed):
    return any(mod == a or mod.startswith(a + ".") for a in allowed)


def test_sitl_core_imports_only_the_hardware_interface_from_autopilot():
    allowed = SITL_CORE_MAY_IMPORT
    bad = []
    for name in SITL_CORE:
        p = os.path.join(ROOT, "sitl", name + ".py")
        if not os.path.exists(p):
            continue
        for m, ln in imports(p):
            if _top(m) != "autopilot" or m == "autopilot":
                continue
            if not _allowed(m, allowed):
                bad.append(f"{_rel(p)}:{ln} imports {m}")
    # "from autopilot import X" is recorded both as "autopilot" and "autopilot.X": X must be allowed
    assert not bad, "\n".join(bad)


def test_gcs_scripts_only_share_the_world_file_and_conversions():
    if not os.path.isdir(os.path.join(ROOT, "gcs_scripts")):
        pytest.skip("no gcs_scripts/")
    bad = []
    for p in _py_files("gcs_scripts"):
        if _rel(p) == "gcs_scripts/rehearsal/flight.py":
            continue   # the rehearsal's in-process composition (make_vehicle + MavlinkVehicle), like sitl/vehicle.py
        for m, ln in imports(p):
            t = _top(m)
            if m in ("sitl", "autopilot"):
                continue   # "from X import Y" is also recorded as "X.Y", checked below
            if (t == "autopilot" and not _allowed(m, GCS_MAY_IMPORT)) or \
                    (t == "sitl" and not _allowed(m, ("sitl.world",))):
                bad.append(f"{_rel(p)}:{ln} imports {m}")
    assert not bad, "\n".join(bad)


def test_autopilot_is_pure():
    bad = []
    for p in _py_files("autopilot"):
        rel = _rel(p).split(os.sep)
        if (len(rel) > 2 and rel[1] in ("shell", "tools")) or rel[-1] == "__main__.py":
            continue   # the shell: sockets, sessions and clocks live here (process entry points included)
        for m, ln in imports(p):
            if _top(m) in IMPURE:
                bad.append(f"{_rel(p)}:{ln} imports {m}")
    assert not bad, "\n".join(bad)


def test_import_parser_resolves_relative_imports(tmp_path):
    # sitl/lockstep.py's "from .dynamics import Dynamics" is sitl.dynamics
    mods = [m for m, _ in imports(os.path.join(ROOT, "sitl", "lockstep.py"))]
    assert "sitl.dynamics" in mods and "autopilot.frames" in mods


def _module_name(path):
    return ".".join(_package_of(path))


def _import_graph(sub):
    """Module -> set of project modules it imports (ast, function-level imports included).

    An imported name is mapped to the longest module prefix that is a file of the tree, so
    ``from autopilot.messages import Events`` is an edge to ``autopilot.messages``.
    """
    files = {_module_name(p): p for p in _py_files(sub)}
    graph = {}
    for mod, p in files.items():
        deps = set()
        for m, _ in imports(p):
            parts = m.split(".")
            while parts and ".".join(parts) not in files:
                parts.pop()
            target = ".".join(parts)
            if parts and target != mod:
                deps.add(target)
        graph[mod] = deps
    return graph


def _cycles(graph):
    """One cycle (a list of modules, first repeated last) per strongly connected component of the graph."""
    index, low, on_stack, scc_stack, sccs = {}, {}, set(), [], []

    def strongconnect(v):        # Tarjan 1972; recursion depth is bounded by the module count
        index[v] = low[v] = len(index)
        scc_stack.append(v)
        on_stack.add(v)
        for w in sorted(graph.get(v, ())):
            if w not in index:
                strongconnect(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = scc_stack.pop()
                on_stack.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                sccs.append(set(comp))

    for v in sorted(graph):
        if v not in index:
            strongconnect(v)
    return sorted(_shortest_cycle(graph, comp) for comp in sccs)


def _shortest_cycle(graph, comp):
    """The shortest cycle through the component's first module (breadth-first inside the component)."""
    start = min(comp)
    prev, frontier, last = {}, [start], None
    while last is None:
        nxt = []
        for v in frontier:
            for w in sorted(graph[v] & comp):
                if w == start:
                    last = v
                    break
                if w not in prev:
                    prev[w] = v
                    nxt.append(w)
            if last is not None:
                break
        frontier = nxt
    path = [last]
    while path[-1] != start:
        path.append(prev[path[-1]])
    return path[::-1] + [start]


def test_params_is_the_bottom_floor():
    # autopilot/params.py (ParamDef, ParamStore) is imported by every module that declares PARAMS: it imports
    # nothing of the project (the composed table is autopilot.param_table)
    p = os.path.join(ROOT, "autopilot", "params.py")
    bad = [f"{_rel(p)}:{ln} imports {m}" for m, ln in imports(p) if _top(m) in ("autopilot", "sitl")]
    assert not bad, "\n".join(bad)


def test_autopilot_import_graph_has_no_cycle():
    cycles = _cycles(_import_graph("autopilot"))
    assert not cycles, "import cycles:\n" + "\n".join(" -> ".join(c) for c in cycles)


def test_cycle_finder_reports_a_cycle():
    # Given a -> b -> c -> a and a -> d / Then the one cycle, as a list
    g = {"a": {"b", "d"}, "b": {"c"}, "c": {"a"}, "d": set()}
    assert _cycles(g) == [["a", "b", "c", "a"]]
    assert _cycles({"a": {"b"}, "b": set()}) == []
