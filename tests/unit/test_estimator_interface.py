"""The estimator interface: one Protocol, one factory, and the estimation package below the shell.

Given the registry of :mod:`autopilot.estimation.factory`, make_estimator builds each kind's class,
"truth" means no estimator and anything else is refused by name; both estimators have every member of
:class:`autopilot.estimation.interface.Estimator`; no module of ``autopilot/estimation`` imports the shell.
"""
from __future__ import annotations

import ast
import inspect
import pathlib

import pytest

from autopilot.estimation.ekf import EkfEstimator
from autopilot.estimation.external import ExternalEstimator
from autopilot.estimation.factory import ESTIMATOR_KINDS, REGISTRY, make_estimator
from autopilot.estimation.interface import ESTIMATOR_MEMBERS, Estimator
from autopilot.param_table import build_registry

ESTIMATION_DIR = pathlib.Path(__file__).resolve().parents[2] / "autopilot" / "estimation"


@pytest.mark.parametrize("kind, cls", [("ekf", EkfEstimator), ("external", ExternalEstimator)])
def test_factory_builds_the_registered_class(kind, cls):
    # Given the flight stack's parameters
    params = build_registry()
    # When an estimator of a registered kind is made
    est = make_estimator(kind, params)
    # Then it is an instance of that kind's class and satisfies the Protocol
    assert type(est) is cls
    assert isinstance(est, Estimator)


def test_truth_means_no_estimator():
    # Given / When "truth" is asked for / Then there is no estimator (fly on ground truth)
    assert make_estimator("truth", build_registry()) is None


def test_unknown_kind_raises_naming_it_and_the_known_ones():
    # Given a kind nobody registered / When it is asked for / Then ValueError names it and every known kind
    with pytest.raises(ValueError) as err:
        make_estimator("kalman9000", build_registry())
    msg = str(err.value)
    assert "kalman9000" in msg
    for kind in ESTIMATOR_KINDS:
        assert kind in msg


def test_kinds_are_the_registry_plus_truth():
    assert set(ESTIMATOR_KINDS) == set(REGISTRY) | {"truth"}
    assert set(REGISTRY) == {"ekf", "external"}


def test_protocol_members_are_the_listed_ones():
    # The documented member list and the Protocol agree (so the checks below check everything)
    declared = {n for n in vars(Estimator) if not n.startswith("_")} | set(Estimator.__annotations__)
    assert declared == set(ESTIMATOR_MEMBERS)


@pytest.mark.parametrize("cls", [EkfEstimator, ExternalEstimator])
def test_both_estimators_have_every_protocol_member(cls):
    # Given a fresh instance
    est = cls(build_registry())
    # Then every member exists; the methods are callable and take the Protocol's arguments
    for name in ESTIMATOR_MEMBERS:
        assert hasattr(est, name), f"{cls.__name__} lacks {name}"
    for name in ("update", "position_covariance_ned", "velocity_covariance_ned", "attitude_covariance"):
        want = list(inspect.signature(getattr(Estimator, name)).parameters)[1:]
        have = list(inspect.signature(getattr(est, name)).parameters)
        assert have == want, f"{cls.__name__}.{name}{have} != {want}"
    for name in ("state", "status", "origin"):
        assert isinstance(inspect.getattr_static(cls, name), property), f"{cls.__name__}.{name} is not a property"
    assert isinstance(est.source, int)
    assert len(est.position_covariance_ned()) == 3


def _imported_modules(path: pathlib.Path) -> set[str]:
    tree = ast.parse(path.read_text(), filename=str(path))
    mods: set[str] = set()
    for node in ast.walk(tree):                     # also function-local (lazy) imports
        if isinstance(node, ast.Import):
            mods.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            pkg = "autopilot.estimation".split(".")
            base = ".".join(pkg[:len(pkg) - node.level + 1]) if node.level else ""
            mod = ".".join(p for p in (base, node.module or "") if p)
            mods.add(mod)
            mods.update(f"{mod}.{a.name}" for a in node.names)
    return mods


def test_estimation_never_imports_the_shell():
    # Given every module of autopilot/estimation
    files = sorted(ESTIMATION_DIR.glob("*.py"))
    assert files
    # Then none imports autopilot.shell (the shell sits above the estimators), not even lazily
    for f in files:
        bad = {m for m in _imported_modules(f) if m == "autopilot.shell" or m.startswith("autopilot.shell.")}
        assert not bad, f"{f.name} imports {sorted(bad)}"
    # and the process entry point left the package
    assert not (ESTIMATION_DIR / "__main__.py").exists()
