"""sitl.world: validation errors, exact distances, vectorised checks."""
import json
import math

import numpy as np
import pytest

from sitl.world import World, WorldError, load_world

BASE = {"bounds": [0, 0, 0, 10, 10, 10], "start": [1, 1, 1], "goal": [9, 9, 9], "goal_radius": 1.0,
        "safety_radius": 0.5, "max_edge": 2.0,
        "obstacles": [{"type": "box", "min": [4, 4, 0], "max": [6, 6, 5]},
                      {"type": "cylinder", "center": [2, 8], "radius": 1.0, "zmin": 0, "zmax": 4}]}


def _write(tmp_path, obj, name="world.json"):
    p = tmp_path / name
    p.write_text(obj if isinstance(obj, str) else json.dumps(obj))
    return p


def _err(tmp_path, obj):
    p = _write(tmp_path, obj)
    with pytest.raises(WorldError) as ei:
        load_world(p)
    msg = str(ei.value)
    assert "\n" not in msg and str(p) in msg
    return msg


def test_load_ok(tmp_path):
    w = load_world(_write(tmp_path, BASE))
    assert w.boxes.mins.shape == (1, 3) and w.cylinders.radii.tolist() == [1.0]
    assert w.safety_radius == 0.5 and w.max_edge == 2.0 and w.goal_radius == 1.0
    assert w.contains([5, 5, 10]) and not w.contains([5, 5, 10.01])
    assert isinstance(WorldError("x"), ValueError)


@pytest.mark.parametrize("mutate, expect", [
    (lambda d: d["obstacles"].append({"type": "sphere", "center": [1, 1, 1]}), "obstacles[2]: unknown type 'sphere'"),
    (lambda d: d.pop("goal"), "goal: missing required key"),
    (lambda d: d["obstacles"][1].update(radius=-1.0), "obstacles[1]: cylinder radius must be > 0"),
    (lambda d: d["obstacles"][0].update(min=[7, 4, 0]), "obstacles[0]: box min x 7 > max x 6"),
    (lambda d: d.update(bounds=[0, 0, 0, 10, 10]), "bounds: expected 6 numbers"),
    (lambda d: d.update(bounds=[0, 0, 5, 10, 10, 5]), "bounds: zmin 5 must be < zmax 5"),
    (lambda d: d.update(safety_radius=-0.1), "safety_radius: must be >= 0"),
    (lambda d: d.update(start=[1, "a", 1]), "start[1]: expected a number"),
    (lambda d: d.update(max_edge=True), "max_edge: expected a number"),
    (lambda d: d["obstacles"][1].pop("zmax"), "obstacles[1]: cylinder missing key 'zmax'"),
    (lambda d: d.update(obstacles={"type": "box"}), "obstacles: expected a list"),
    (lambda d: d["obstacles"][1].update(zmin=5, zmax=4), "obstacles[1]: cylinder zmin 5 > zmax 4"),
])
def test_validation_errors(tmp_path, mutate, expect):
    d = json.loads(json.dumps(BASE))
    mutate(d)
    msg = _err(tmp_path, d)
    assert expect in msg, msg


def test_malformed_json_and_missing_file(tmp_path):
    msg = _err(tmp_path, '{"bounds": [0, 0, 0,')
    assert "invalid JSON at line 1" in msg
    msg = _err(tmp_path, "[1, 2]")
    assert "top level must be a JSON object" in msg
    with pytest.raises(WorldError, match="nope.json: cannot read"):
        load_world(tmp_path / "nope.json")


def test_from_dict_source_in_message():
    with pytest.raises(WorldError, match=r"^mine: obstacles\[0\]: unknown type 'cone'$"):
        World.from_dict({**BASE, "obstacles": [{"type": "cone"}]}, source="mine")


def test_distance_hand_computed():
    w = World.from_dict(BASE)
    # box [4,6]x[4,6]x[0,5]
    assert w.distance([5, 5, 7]) == pytest.approx(2.0)  # above the top face
    assert w.distance([3, 5, 2]) == pytest.approx(1.0)  # beside a face
    assert w.distance([3, 3, 6]) == pytest.approx(math.sqrt(3.0))  # corner
    assert w.distance([5, 5, 2]) == 0.0  # inside
    # cylinder centre (2,8), R 1, z 0..4
    assert w.distance([2, 5.5, 2]) == pytest.approx(1.5)  # radial (the box is farther)
    assert w.distance([2, 8, 6]) == pytest.approx(2.0)  # above the cap
    assert w.distance([2 + 2 / math.sqrt(2), 8 + 2 / math.sqrt(2), 5]) == pytest.approx(math.sqrt(2.0))  # rim
    d = w.distance(np.array([[5, 5, 7], [3, 5, 2]]))
    assert d.shape == (2,) and np.allclose(d, [2.0, 1.0])
    assert World.from_dict({**BASE, "obstacles": []}).distance([1, 1, 1]) == math.inf


def test_point_collides_and_points_clear_match_distance():
    w = World.from_dict(BASE)
    assert w.point_collides([3.6, 5, 2])  # 0.4 < 0.5
    assert not w.point_collides([3.4, 5, 2])
    assert w.point_collides([3.4, 5, 2], margin=0.7)
    assert w.point_collides([-0.1, 5, 5])  # out of bounds
    rng = np.random.default_rng(0)
    P = rng.random((5000, 3)) * 12 - 1
    for r in (0.3, 0.5, 1.2):
        expect = w.contains(P) & (w.distance(P) >= r)
        assert np.array_equal(w.points_clear(P, r), expect)


def test_segments_free_guarantee():
    w = World.from_dict(BASE)
    rng = np.random.default_rng(1)
    A = rng.random((3000, 3)) * 10
    B = np.clip(A + rng.normal(size=(3000, 3)) * 2.0, 0, 10)
    r = 0.5
    free = w.segments_free(A, B, r)
    t = np.linspace(0, 1, 400)
    for i in np.flatnonzero(free)[:400]:
        P = A[i] + t[:, None] * (B[i] - A[i])
        assert w.distance(P).min() >= r - 1e-9
    # a segment through the box is blocked, one well clear is free
    assert not w.segment_free([3, 5, 2], [7, 5, 2])
    assert w.segment_free([1, 1, 8], [9, 1, 8])
    assert not w.segment_free([3.55, 1, 2], [3.55, 3.9, 2], radius=0.5)  # 0.45 from the box face at x=4
    assert w.segment_free([3.45, 1, 2], [3.45, 3.0, 2], radius=0.5)
    assert w.segments_free([[1, 1, 8]], [[1, 1, 11]], 0.5).tolist() == [False]  # leaves the bounds
