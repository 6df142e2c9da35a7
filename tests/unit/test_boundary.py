"""The flight stack's typed boundary is the only way in (issue 9): checked on the source, nothing imported.

* Outside ``autopilot/`` core (the shell, the MAVLink side, the bus, the simulator, tests, benchmarks,
  ground scripts) nothing reads or writes a member of the flight stack other than its boundary:
  ``step``, ``command``, ``status``, ``set_offboard``, ``set_manual``, ``set_link_state``,
  ``set_truth_origin``.  Any attribute access on a name that holds the stack (``stack``, ``st``/``self.stack``
  and ``*.stack``) is checked.
* The simulator core does not know the flight stack (no ``FlightStack``, no ``stack`` member).
* The bus never patches another object's methods (no assignment to ``*.sample_sensors``).
"""
from __future__ import annotations

import ast
import os

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
BOUNDARY = {"step", "command", "status", "set_offboard", "set_manual", "set_link_state", "set_truth_origin"}
# the core modules that compose the stack and may use its members (the stack itself, and nothing else)
CORE_OWNERS = {os.path.join("autopilot", "flight_stack.py")}
# gcs_scripts/ and examples/ cannot reach the stack at all (they talk MAVLink only: tests/unit/test_layout.py)
CHECKED_DIRS = ("autopilot", "sitl", "tests", "bench")


def _files():
    for sub in CHECKED_DIRS:
        for dirpath, dirnames, filenames in os.walk(os.path.join(ROOT, sub)):
            dirnames[:] = [d for d in dirnames if d not in ("__pycache__", ".venv")]
            for f in sorted(filenames):
                if f.endswith(".py"):
                    path = os.path.join(dirpath, f)
                    rel = os.path.relpath(path, ROOT)
                    if rel not in CORE_OWNERS:
                        yield rel, path


def _stack_accesses(tree: ast.AST):
    """(line, attribute) for every ``<x>.stack.<attr>`` and ``stack.<attr>`` in the tree."""
    for node in ast.walk(tree):
        if not isinstance(node, ast.Attribute):
            continue
        v = node.value
        holder = (isinstance(v, ast.Name) and v.id == "stack") or (isinstance(v, ast.Attribute) and v.attr == "stack")
        if holder:
            yield node.lineno, node.attr


def test_nobody_reaches_into_the_flight_stack():
    # Given every Python file outside the stack's own module
    bad = []
    for rel, path in _files():
        with open(path, encoding="utf-8") as f:
            tree = ast.parse(f.read(), filename=path)
        # When we list the attributes read or written through a name that holds the stack
        for line, attr in _stack_accesses(tree):
            if attr not in BOUNDARY:
                bad.append(f"{rel}:{line}: stack.{attr}")
    # Then only the boundary is used
    assert not bad, "flight stack internals used outside the core:\n" + "\n".join(bad)


@pytest.mark.parametrize("mod", ["lockstep", "dynamics", "sensors", "environment", "world", "battery"])
def test_simulator_core_does_not_know_the_flight_stack(mod):
    path = os.path.join(ROOT, "sitl", f"{mod}.py")
    with open(path, encoding="utf-8") as f:
        src = f.read()
    tree = ast.parse(src)
    names = {n.id for n in ast.walk(tree) if isinstance(n, ast.Name)}
    attrs = {n.attr for n in ast.walk(tree) if isinstance(n, ast.Attribute)}
    assert "FlightStack" not in names and "stack" not in attrs, f"sitl/{mod}.py refers to the flight stack"


def test_no_monkey_patching_of_the_simulation():
    bad = []
    for rel, path in _files():
        with open(path, encoding="utf-8") as f:
            tree = ast.parse(f.read(), filename=path)
        for node in ast.walk(tree):
            if isinstance(node, ast.Assign):
                for t in node.targets:
                    if isinstance(t, ast.Attribute) and t.attr in ("sample_sensors", "physics", "advance", "step"):
                        bad.append(f"{rel}:{node.lineno}: assigns .{t.attr}")
    assert not bad, "\n".join(bad)
