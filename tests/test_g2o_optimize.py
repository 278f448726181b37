"""g2o reading/writing and 2D pose-graph optimisation (chordal initialisation + GTSAM LM)."""

from __future__ import annotations

import math
from pathlib import Path

import gtsam
import numpy as np
import pytest

from graphmap.errors import GraphmapError, InputError
from graphmap.io.g2o import (
    Edge, PoseGraphData, format_g2o, from_gtsam, odometry_guess, parse_g2o, read_g2o, to_gtsam, write_g2o,
)
from graphmap.optimize import chordal_initialization, chordal_values, optimize_pose_graph

POSEGRAPH = Path(__file__).resolve().parents[2] / "shared" / "data" / "posegraph"


def _data(name: str) -> PoseGraphData:
    path = POSEGRAPH / name
    assert path.exists(), f"{path} is missing: the tests need ../shared next to the checkout"
    return read_g2o(path)


def _random_info(rng: np.random.Generator) -> np.ndarray:
    a = rng.normal(size=(3, 3))
    return a @ a.T + 3 * np.eye(3)


def _assert_same(a: PoseGraphData, b: PoseGraphData) -> None:
    assert a.vertices == b.vertices
    assert a.fixed == b.fixed
    assert len(a.edges) == len(b.edges)
    for ea, eb in zip(a.edges, b.edges):
        assert (ea.i, ea.j) == (eb.i, eb.j)
        assert np.array_equal(ea.measurement, eb.measurement)
        assert np.array_equal(ea.information, eb.information)


# ---------------------------------------------------------------- reading and writing

def test_round_trip_is_exact_with_full_information(tmp_path: Path) -> None:
    rng = np.random.default_rng(1)
    data = PoseGraphData(
        vertices={0: (0.0, 0.0, 0.0), 1: (1 / 3, -2.5e17, math.pi), 7: (1e-300, 0.1, -0.7)},
        edges=[Edge(0, 1, np.array([0.1, 1 / 7, -3.0e-12]), _random_info(rng)),
               Edge(1, 7, rng.normal(size=3), _random_info(rng))],
        fixed=[0],
    )
    path = tmp_path / "out" / "graph.g2o"
    write_g2o(path, data)
    back = read_g2o(path)
    _assert_same(data, back)
    assert not np.allclose(back.edges[0].information, np.diag(np.diag(back.edges[0].information)))
    assert np.array_equal(back.edges[0].information, back.edges[0].information.T)
    assert format_g2o(back) == path.read_text()


def test_round_trip_of_a_benchmark_file(tmp_path: Path) -> None:
    data = _data("CSAIL.g2o")
    assert (len(data.vertices), len(data.edges)) == (0, 1172)
    e = data.edges[0]
    assert (e.i, e.j) == (0, 1)
    assert np.array_equal(e.measurement, [0.082760, 0.003050, 0.284020])
    assert e.information[0, 1] == e.information[1, 0] == 13825.498244
    assert e.information[2, 2] == 6065.357771
    write_g2o(tmp_path / "csail.g2o", data)
    _assert_same(data, read_g2o(tmp_path / "csail.g2o"))


def test_fix_comments_and_other_tags() -> None:
    text = ("# header\nVERTEX_SE2 0 0 0 0\nVERTEX_SE2 1 1 0 0  # trailing comment\n"
            "EDGE_SE2 0 1 1 0 0 1 0 0 1 0 1\nFIX 0\n"
            "VERTEX_XY 5 1 2\nVERTEX_XY 6 1 2\nEDGE_SE2_XY 0 5 1 1 1 0 1\n")
    data = parse_g2o(text, "g.g2o")
    assert data.fixed == [0]
    assert data.ignored == {"VERTEX_XY": 2, "EDGE_SE2_XY": 1}
    assert len(data.edges) == 1 and data.vertices[1] == (1.0, 0.0, 0.0)


@pytest.mark.parametrize("line, message", [
    ("EDGE_SE2 0 1 1 0 0 1 0 0 1 0", "malformed EDGE_SE2 line"),
    ("EDGE_SE2 0 1 1 0 zero 1 0 0 1 0 1", "not a number"),
    ("EDGE_SE2 0 1 1 0 nan 1 0 0 1 0 1", "non-finite"),
    ("EDGE_SE2 0 1 1 0 0 1 2 0 1 0 1", "not positive definite"),
    ("EDGE_SE2 0 0 1 0 0 1 0 0 1 0 1", "to itself"),
    ("EDGE_SE2 0 x 1 0 0 1 0 0 1 0 1", "not an integer"),
    ("VERTEX_SE2 1 0 0", "malformed VERTEX_SE2 line"),
    ("VERTEX_SE2 0 1 1 1", "duplicate VERTEX_SE2 0 (first on line 1)"),
    ("FIX", "malformed FIX line"),
])
def test_malformed_line_names_file_and_line(tmp_path: Path, line: str, message: str) -> None:
    path = tmp_path / "bad.g2o"
    path.write_text(f"VERTEX_SE2 0 0 0 0\nVERTEX_SE2 1 1 0 0\n{line}\n")
    with pytest.raises(InputError) as exc:
        read_g2o(path)
    text = str(exc.value)
    assert text.startswith(f"{path}:3: ") and message in text and "\n" not in text


def test_edge_to_vertex_without_guess_is_an_error() -> None:
    with pytest.raises(InputError, match=r"^g\.g2o:2: EDGE_SE2 0 2 refers to vertex 2"):
        parse_g2o("VERTEX_SE2 0 0 0 0\nEDGE_SE2 0 2 1 0 0 1 0 0 1 0 1\n", "g.g2o")


def test_missing_file(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="nope.g2o: no such file"):
        read_g2o(tmp_path / "nope.g2o")


# ---------------------------------------------------------------- GTSAM conversion

def test_to_gtsam_uses_full_information_and_odometry_chain() -> None:
    data = _data("CSAIL.g2o")
    graph, values = to_gtsam(data)
    assert graph.size() == len(data.edges) + 1  # + prior on vertex 0
    assert values.size() == 1045
    assert np.allclose(graph.at(0).noiseModel().information(), data.edges[0].information)
    # odometry chain: pose 2 = pose 0 (+) z01 (+) z12
    z01, z12 = (gtsam.Pose2(*data.edges[k].measurement) for k in (0, 1))
    assert values.atPose2(2).equals(z01.compose(z12), 1e-12)
    back = from_gtsam(graph, values)
    assert len(back.edges) == len(data.edges)
    assert np.allclose(back.edges[5].information, data.edges[5].information)
    guess = odometry_guess(data)
    assert np.allclose([back.vertices[k] for k in guess], list(guess.values()), rtol=0, atol=1e-12)


# ---------------------------------------------------------------- optimisation

@pytest.mark.parametrize("name, optimum, tolerance", [
    ("intel.g2o", 22.502, 1e-3),
    ("CSAIL.g2o", 20.275, 1e-3),
    ("manhattan.g2o", 1774.52, 1e-3),
])
def test_robust_reaches_the_known_optimum(name: str, optimum: float, tolerance: float) -> None:
    result = optimize_pose_graph(_data(name))
    assert result.final_cost == pytest.approx(optimum, rel=tolerance)
    assert result.init == "chordal" and result.iterations > 0
    assert [s.name for s in result.stages] == ["build graph", "init chordal", "lm from chordal"]
    assert len(result.poses) == result.values.size()


def test_robust_escapes_the_m3500b_local_minimum() -> None:
    data = _data("input_M3500b_g2o.g2o")
    result = optimize_pose_graph(data)
    assert result.final_cost <= 1.2e3  # 1027.69; the README's "best known" is 1117.5
    # same cost under GTSAM's own g2o reader (its graph has no prior; ours costs ~0 at the optimum)
    reference, _ = gtsam.readG2o(str(POSEGRAPH / "input_M3500b_g2o.g2o"), False)
    assert reference.error(result.values) == pytest.approx(result.final_cost, rel=1e-9)
    # plain LM from the file's guesses: far above after 10 iterations (converges near 9.0e3 after ~340)
    plain = optimize_pose_graph(data, "lm", "file", max_iterations=10)
    assert plain.final_cost > 5e3


def test_other_initialisations_and_methods() -> None:
    data = _data("CSAIL.g2o")  # non-diagonal information: LAGO runs on its diagonal
    assert optimize_pose_graph(data, "lm", "lago").final_cost == pytest.approx(20.275, rel=1e-3)
    r = optimize_pose_graph(data, "dogleg", "file")
    assert r.init == "odometry" and r.final_cost == pytest.approx(20.275, rel=1e-3)
    with pytest.raises(GraphmapError, match="unknown optimisation method"):
        optimize_pose_graph(data, "sgd")


def test_warm_start_from_the_optimum_is_kept() -> None:
    data = _data("intel.g2o")
    first = optimize_pose_graph(data)
    again = optimize_pose_graph(data.with_poses(first.poses))
    assert set(again.candidates) == {"chordal", "file"}
    assert again.final_cost == pytest.approx(first.final_cost, rel=1e-6)


# ---------------------------------------------------------------- chordal initialisation

def _synthetic(rng: np.random.Generator, n: int = 60, loops: int = 40):
    theta = np.cumsum(rng.uniform(-1.2, 1.2, n))  # large, wrapping rotations
    theta = np.arctan2(np.sin(theta), np.cos(theta))
    xy = np.cumsum(rng.normal(scale=2.0, size=(n, 2)), axis=0)
    poses = np.column_stack([xy, theta])
    pairs = [(k, k + 1) for k in range(n - 1)]
    pairs += [tuple(rng.choice(n, size=2, replace=False)) for _ in range(loops)]
    i = np.array([p[0] for p in pairs])
    j = np.array([p[1] for p in pairs])
    pose2 = [gtsam.Pose2(*p) for p in poses]
    z = np.array([[r.x(), r.y(), r.theta()] for r in (pose2[a].between(pose2[b]) for a, b in pairs)])
    info = np.array([_random_info(rng) for _ in pairs])
    return poses, (i, j, z, info)


def test_chordal_recovers_a_noise_free_graph_exactly() -> None:
    rng = np.random.default_rng(7)
    truth, edges = _synthetic(rng)
    est = chordal_initialization(edges, len(truth), anchor=3, anchor_pose=tuple(truth[3]))
    assert np.allclose(est[:, :2], truth[:, :2], atol=1e-9)
    dtheta = np.arctan2(np.sin(est[:, 2] - truth[:, 2]), np.cos(est[:, 2] - truth[:, 2]))
    assert np.abs(dtheta).max() < 1e-9


def test_chordal_rejects_a_disconnected_graph() -> None:
    edges = (np.array([0, 2]), np.array([1, 3]), np.zeros((2, 3)), np.tile(np.eye(3), (2, 1, 1)))
    with pytest.raises(GraphmapError, match="2 disconnected parts"):
        chordal_initialization(edges, 4)


def test_chordal_values_initialises_a_keyframe_graph() -> None:
    rng = np.random.default_rng(3)
    truth, (i, j, z, info) = _synthetic(rng, n=30, loops=10)
    key = [gtsam.symbol("x", k) for k in range(len(truth))]
    graph = gtsam.NonlinearFactorGraph()
    huber = gtsam.noiseModel.mEstimator.Huber.Create(1.345)
    for a, b, zz, ii in zip(i, j, z, info):
        noise = gtsam.noiseModel.Robust.Create(huber, gtsam.noiseModel.Gaussian.Information(ii))
        graph.add(gtsam.BetweenFactorPose2(key[a], key[b], gtsam.Pose2(*zz), noise))
    graph.add(gtsam.PriorFactorPose2(key[0], gtsam.Pose2(*truth[0]), gtsam.noiseModel.Unit.Create(3)))
    values = chordal_values(graph)
    for k, p in zip(key, truth):
        assert values.atPose2(k).equals(gtsam.Pose2(*p), 1e-9)
    assert graph.error(values) < 1e-12
