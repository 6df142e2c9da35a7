"""The notes' 2-D histogram filter example, step by step, with hand-computed grids."""
from __future__ import annotations

import itertools

import numpy as np
import pytest

from autopilot.estimation import histogram as hf
from autopilot.estimation import histogram_example as hx

SENSOR = hx.EXAMPLE_SENSOR          # P(marker | at) 0.8, P(marker | N/E/S/W neighbour) 0.4, else 0.05


def grid(cells: dict) -> np.ndarray:
    g = np.zeros(hx.EXAMPLE_SHAPE)
    for rc, v in cells.items():
        g[rc] = v
    return g


@pytest.fixture(scope="module")
def steps():
    return [b for _, b in hx.run_example()]


def test_t0_prior(steps):
    assert np.array_equal(steps[0], grid({(2, 1): 1.0}))


def test_t1_predict(steps):
    # start (2,1), u = east: success -> (2,2) 0.6; stay (2,1); too far (2,3); slip up (1,2); slip down (3,2)
    exp = grid({(2, 2): 0.6, (2, 1): 0.1, (2, 3): 0.1, (1, 2): 0.1, (3, 2): 0.1})
    np.testing.assert_allclose(steps[1], exp, atol=1e-15)


def test_t1_update_no_marker(steps):
    # P(no-marker | x): (2,3) is the marker -> 0.2; (2,2) its west neighbour -> 0.6; others -> 0.95
    un = {(2, 2): 0.6 * 0.6, (2, 1): 0.1 * 0.95, (2, 3): 0.1 * 0.2, (1, 2): 0.1 * 0.95, (3, 2): 0.1 * 0.95}
    eta = 1.0 / sum(un.values())            # 1 / 0.665
    exp = grid({k: v * eta for k, v in un.items()})
    np.testing.assert_allclose(steps[2], exp, atol=1e-15)
    assert steps[2][2, 2] == pytest.approx(0.36 / 0.665)
    assert steps[2][2, 3] == pytest.approx(0.02 / 0.665)


def test_t2_predict(steps):
    b = steps[2]
    a, m, c, n, s = b[2, 1], b[2, 2], b[2, 3], b[1, 2], b[3, 2]     # the five non-zero cells at t=1
    exp = grid({
        (2, 1): 0.1 * a,                                   # a stays
        (2, 2): 0.6 * a + 0.1 * m,                         # a succeeds, m stays
        (1, 2): 0.1 * a + 0.1 * n,                         # a slips up, n stays
        (3, 2): 0.1 * a + 0.1 * s,
        (2, 3): 0.1 * a + 0.6 * m + 0.1 * c + 0.1 * n + 0.1 * s,   # a too far, m ok, c stays, n/s slip in
        (1, 3): 0.1 * m + 0.6 * n,
        (3, 3): 0.1 * m + 0.6 * s,
        (2, 4): 0.1 * m + 0.6 * c,
        (2, 5): 0.1 * c,
        (1, 4): 0.1 * c + 0.1 * n,
        (3, 4): 0.1 * c + 0.1 * s,
        (0, 3): 0.1 * n,
        (4, 3): 0.1 * s,
    })
    np.testing.assert_allclose(steps[3], exp, atol=1e-15)
    assert steps[3][2, 3] == pytest.approx(0.3707, abs=1e-4)


def test_t2_update_marker_and_answer(steps):
    prior = steps[3]
    lik = np.full(hx.EXAMPLE_SHAPE, 0.05)
    lik[2, 3] = 0.8
    for rc in ((1, 3), (3, 3), (2, 2), (2, 4)):
        lik[rc] = 0.4
    exp = lik * prior / (lik * prior).sum()
    np.testing.assert_allclose(steps[4], exp, atol=1e-15)
    (r, c), p = hf.where_is_the_robot(steps[4])
    assert (r, c) == (2, 3)
    assert p == pytest.approx(0.5929, abs=1e-4)


def test_normalisation_and_mass(steps):
    for b in steps:
        assert b.sum() == pytest.approx(1.0, abs=1e-12)
        assert (b >= 0).all()
    rng = np.random.default_rng(0)
    b = rng.random((6, 9))
    for u in hf.ACTIONS:
        assert hf.predict(b, u).sum() == pytest.approx(b.sum(), rel=1e-12)      # mass conservation (walls)
    post = hf.update(b / b.sum(), True, rng.random((6, 9)) > 0.8, **SENSOR)
    assert post.sum() == pytest.approx(1.0, abs=1e-12)


def test_boundary_mass_stays_in_edge_cell():
    b = np.zeros((3, 3))
    b[1, 2] = 1.0                           # east edge, move east: everything but "stay" hits the wall
    out = hf.predict(b, "east")
    assert out[1, 2] == pytest.approx(0.6 + 0.1 + 0.1)   # success, stay, too far
    assert out[0, 2] == pytest.approx(0.1) and out[2, 2] == pytest.approx(0.1)


def _transition_matrix(shape, action):
    rows, cols = shape
    T = np.zeros((rows * cols, rows * cols))
    for r, c in itertools.product(range(rows), range(cols)):
        for p, (dr, dc) in hf.motion_outcomes(action):
            rr = min(rows - 1, max(0, r + dr))
            cc = min(cols - 1, max(0, c + dc))
            T[rr * cols + cc, r * cols + c] += p
    return T


@pytest.mark.parametrize("shape", [(1, 1), (1, 4), (4, 1), (2, 2), (3, 4), (5, 3)])
def test_predict_matches_transition_matrix(shape):
    rng = np.random.default_rng(sum(shape))
    for action in hf.ACTIONS:
        T = _transition_matrix(shape, action)
        np.testing.assert_allclose(T.sum(axis=0), 1.0)                 # column-stochastic
        for _ in range(3):
            b = rng.random(shape)
            b /= b.sum()
            np.testing.assert_allclose(hf.predict(b, action).ravel(), T @ b.ravel(), atol=1e-14)
        for i in range(b.size):                                         # every basis belief
            e = np.zeros(b.size)
            e[i] = 1.0
            np.testing.assert_allclose(hf.predict(e.reshape(shape), action).ravel(), T[:, i], atol=1e-15)


def test_motion_model_directions():
    out = dict((k, v) for v, k in hf.motion_outcomes("east"))
    assert set(out) == {(0, 1), (0, 0), (0, 2), (-1, 1), (1, 1)}
    north = {k for _, k in hf.motion_outcomes("north")}
    assert north == {(-1, 0), (0, 0), (-2, 0), (-1, -1), (-1, 1)}
    with pytest.raises(ValueError):
        hf.predict(np.ones((2, 2)) / 4, "up")


def test_unknown_moving_marker_gives_no_information():
    # marker position uniformly unknown: likelihood is flat away from the edges -> belief unchanged there
    shape = (9, 9)
    pm = np.full(shape, 1.0 / 81)
    lik = hf.likelihood(True, pm, **SENSOR)
    inner = lik[1:-1, 1:-1]
    assert np.ptp(inner) < 1e-12
    b = np.zeros(shape)
    b[3:6, 3:6] = 1.0 / 9
    np.testing.assert_allclose(hf.update(b, True, pm, **SENSOR), b, atol=1e-12)
    # a point-mass distribution equals the boolean marker map
    m = np.zeros(shape, dtype=bool)
    m[4, 4] = True
    np.testing.assert_allclose(hf.likelihood(False, m.astype(float), **SENSOR), hf.likelihood(False, m, **SENSOR))


def test_cli_demo(tmp_path, capsys):
    assert hx.main(["--png", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "Where is the robot?" in out and "(row 2, col 3)" in out
    assert len(list(tmp_path.glob("*.png"))) == 5
