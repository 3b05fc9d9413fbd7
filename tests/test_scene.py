"""The Foxglove scene messages and the Foxglove layout's references to logged fields."""

from __future__ import annotations

import json
import math
import operator
import re

import numpy as np
import pytest
from mcap.reader import make_reader
from support.runlog import (
    ARM,
    MAX_FORCE,
    ROOT,
    STROKE,
    A,
    B,
    validate,
)

import gpcbench
from gpcbench.experiment import run_experiment
from gpcbench.log import TOPICS, layout, scene

# --- scene ---------------------------------------------------------------------------------


def test_carriage_positions_follow_the_drive_layout():
    q = [0.01, -0.02, 0.03, -0.04]
    np.testing.assert_array_equal(
        scene.carriage_positions(q, A, B), [[-A, 0.01], [A, -0.02], [0.03, B], [-0.04, -B]]
    )
    update = scene.dynamic_scene(
        1_500_000_000, q, A, B, [0.0, 80.0, -160.0, 1e4], MAX_FORCE, [0.02, -0.03]
    )
    carriages, ref_now = update["entities"]
    assert (carriages["id"], ref_now["id"]) == ("carriages", "ref_now")
    assert carriages["timestamp"] == {"sec": 1, "nsec": 500_000_000}
    positions = [
        (c["pose"]["position"]["x"], c["pose"]["position"]["y"], c["pose"]["position"]["z"])
        for c in carriages["cubes"]
    ]
    assert positions == [(-A, 0.0, 0.01), (A, 0.0, -0.02), (0.03, 0.0, B), (-0.04, 0.0, -B)]
    colors = [(c["color"]["r"], c["color"]["g"]) for c in carriages["cubes"]]
    assert colors == [(0.0, 1.0), (0.5, 0.5), (1.0, 0.0), (1.0, 0.0)]  # green -> red, clipped
    assert ref_now["spheres"][0]["pose"]["position"] == {"x": 0.02, "y": 0.0, "z": -0.03}
    assert carriages["lifetime"] == {"sec": 0, "nsec": 0}  # replaced by id each step
    assert not validate(update, TOPICS["/robot/scene"].schema)
    with pytest.raises(ValueError, match="q must have 4 elements"):
        scene.dynamic_scene(0, [0.0] * 3, A, B, [0.0] * 4, MAX_FORCE, [0.0, 0.0])


def _rotate(q, v):
    """Rotate vector v by unit quaternion q = (x, y, z, w)."""
    u, w = np.array(q[:3]), q[3]
    return v + 2 * w * np.cross(u, v) + 2 * np.cross(u, np.cross(u, v))


@pytest.mark.parametrize("psi", [0.0, 0.1, -0.17, math.pi / 2, 3.0])
def test_frame_transform_sign_convention(psi):
    tf = scene.frame_transform(2_020_000_000, 0.05, -0.03, psi)
    assert tf["timestamp"] == {"sec": 2, "nsec": 20_000_000}
    assert (tf["parent_frame_id"], tf["child_frame_id"]) == ("world", "platform")
    assert tf["translation"] == {"x": 0.05, "y": 0.0, "z": -0.03}
    r = tf["rotation"]
    q = (r["x"], r["y"], r["z"], r["w"])
    assert math.isclose(math.fsum(c * c for c in q), 1.0, rel_tol=1e-15)
    assert r["x"] == r["z"] == 0.0 and r["y"] == -math.sin(psi / 2)
    # psi turns the platform's local +x toward world +z (counterclockwise in the x-z plane).
    c, s = math.cos(psi), math.sin(psi)
    np.testing.assert_allclose(_rotate(q, np.array([1.0, 0, 0])), [c, 0, s], atol=1e-15)
    np.testing.assert_allclose(_rotate(q, np.array([0, 0, 1.0])), [-s, 0, c], atol=1e-15)
    np.testing.assert_allclose(_rotate(q, np.array([0, 1.0, 0])), [0, 1, 0], atol=1e-15)
    assert not validate(tf, TOPICS["/tf"].schema)


def test_static_scene_entities():
    path = np.c_[np.linspace(0, 0.1, 7), np.zeros(7)]
    update = scene.static_scene(0, A, B, ARM, STROKE, path)
    entities = {e["id"]: e for e in update["entities"]}
    assert list(entities) == ["guides", "workspace", "reference", "platform"]
    guides = entities["guides"]["lines"][0]
    assert guides["type"] == scene.LINE_LIST and len(guides["points"]) == 8
    xz = [(p["x"], p["z"]) for p in guides["points"]]
    assert xz[:4] == [(-A, -STROKE), (-A, STROKE), (A, -STROKE), (A, STROKE)]
    assert xz[4:] == [(-STROKE, B), (STROKE, B), (-STROKE, -B), (STROKE, -B)]
    box = entities["workspace"]["lines"][0]
    assert box["type"] == scene.LINE_LOOP and {abs(p["x"]) for p in box["points"]} == {0.12}
    strip = entities["reference"]["lines"][0]
    assert strip["type"] == scene.LINE_STRIP and len(strip["points"]) == 7
    platform = entities["platform"]
    assert platform["frame_id"] == "platform" and platform["frame_locked"] is True
    arms = [(p["x"], p["z"]) for p in platform["lines"][0]["points"]]
    assert arms == [(-ARM, 0.0), (ARM, 0.0), (0.0, -ARM), (0.0, ARM)]
    assert all(e["frame_id"] == "world" for i, e in entities.items() if i != "platform")
    assert not validate(update, TOPICS["/robot/scene"].schema)
    with pytest.raises(ValueError, match=r"shape \(n, 2\)"):
        scene.static_scene(0, A, B, ARM, STROKE, np.zeros(3))


# --- Foxglove layout -----------------------------------------------------------------------


def _panels(node):
    if node.get("type") == "panel":
        yield node
    for item in node.get("items", []):
        yield from _panels(item["content"])


SHIPPED = ROOT / "configs" / "foxglove" / "layout.json"
_MATH = re.compile(r"@(mul|div|add|sub)\((-?\d+(\.\d+)?)\)|@(abs|negative|degrees)")


@pytest.fixture(scope="module")
def real_run(tmp_path_factory):
    """A short closed-loop run's run.mcap: its first message per topic and its channel counts."""
    cfg = gpcbench.load_config({"trajectory": {"type": "point", "duration": 0.4, "hold": 0.2},
                                "simulation": {"steady_state_window": 0.1, "settle_time": 0.1}})
    res = run_experiment(cfg, out=tmp_path_factory.mktemp("layout"), report=False)
    first: dict[str, dict] = {}
    with open(res.run_dir / "run.mcap", "rb") as handle:
        reader = make_reader(handle)
        counts = reader.get_summary().statistics.channel_message_counts
        channels = reader.get_summary().channels
        for _, channel, message in reader.iter_messages():
            first.setdefault(channel.topic, json.loads(message.data))
    return first, {channels[cid].topic: n for cid, n in counts.items()}, set(c.topic for c in channels.values())


def _resolve(path: str, first: dict[str, dict]):
    """The value a message path picks from the first message of its topic (KeyError if none)."""
    topic = next(t for t in sorted(first, key=len, reverse=True) if path == t or path.startswith(t + "."))
    value = first[topic]
    fields, _, math_part = path[len(topic):].partition(".@")
    for part in filter(None, fields.replace("[", ".[").split(".")):
        value = value[int(part[1:-1])] if part.startswith("[") else value[part]
    for function in filter(None, ("@" + math_part).split(".") if math_part else []):
        match = _MATH.fullmatch(function)
        assert match, f"{path}: unknown message-path function {function}"
        if match.group(1):
            value = {"mul": operator.mul, "div": operator.truediv, "add": operator.add,
                     "sub": operator.sub}[match.group(1)](value, float(match.group(2)))
    return value


def test_the_shipped_layout_is_the_one_built_with_the_sdk_classes():
    # configs/foxglove/layout.json is generated (python -m gpcbench.log.layout ...), not hand-kept.
    assert SHIPPED.read_text() == layout.layout_json()


def test_every_layout_path_resolves_against_a_real_run(real_run):
    first, counts, channels = real_run
    shipped = json.loads(SHIPPED.read_text())
    paths = layout.message_paths(shipped)
    assert paths
    for path in paths:
        value = _resolve(path, first)
        if path in first:  # a whole topic: the 3D scene and the log panel
            continue
        kind = (bool,) if ".saturated[" in path else (int, float)
        assert isinstance(value, kind) and not (isinstance(value, bool) and kind != (bool,)), (path, value)
    # what the issue asks the view to show
    for needed in ("/tracking/error.position.@mul(1000000)", "/estimate.x.@mul(1000)", "/state.x.@mul(1000)",
                   "/measurement.fk_residual.@mul(1000000)", "/control/drive_force.commanded[0]",
                   "/control/drive_force.applied[0]", "/control/drive_force.saturated[3]",
                   "/control/drive_force.internal_force", "/controller/stats.stages.solve", "/log",
                   "/robot/scene"):
        assert needed in paths
    # no channel without messages, and every topic of the run is in the file
    assert channels == set(TOPICS)
    assert all(n > 0 for n in counts.values()), counts
    # the 3D panel: phi 90 deg and theta 0, the camera on -y looking along +y at the x-z plane
    three_d = next(p for p in _panels(shipped["content"]) if p["panelType"] == "ThreeDee")["config"]
    assert three_d["followTf"] == "world" and three_d["topics"]["/robot/scene"]["visible"]
    assert (three_d["cameraState"]["phi"], three_d["cameraState"]["thetaOffset"]) == (90, 0)


def test_a_path_that_does_not_resolve_is_caught(real_run):
    first, _, _ = real_run
    with pytest.raises(KeyError):
        _resolve("/state.x_mm", first)
    with pytest.raises(AssertionError, match="unknown message-path function"):
        _resolve("/state.x.@scale(3)", first)


def test_carriage_colours_scale_to_the_run_or_to_the_limit(tmp_path):
    # Against the limit alone a run at a fifth of it stays one green; against the run's own peak
    # so far it uses the whole green -> red range, and a run at the limit shows red there.
    from gpcbench.experiment import ClosedLoop
    from gpcbench.log import RunLogger
    from gpcbench.log.recorder import FORCE_SCALE_FLOOR, McapRecorder

    cfg = gpcbench.load_config({"trajectory": {"type": "point", "duration": 0.4, "hold": 0.2},
                                "simulation": {"steady_state_window": 0.1, "settle_time": 0.1}})
    records: list = []
    ClosedLoop(cfg).run([records.append])
    peak = max(float(np.abs(r.applied).max()) for r in records)
    for limit in (10 * peak, peak / 2):
        path = tmp_path / f"{limit:g}.mcap"
        with RunLogger(path, sample_time=cfg.simulation.sample_time, metadata={}) as logger:
            recorder = McapRecorder(logger, np.zeros((2, 2)), guide_half_distance_x=A, guide_half_distance_z=B,
                                    arm_length=ARM, stroke=STROKE, max_drive_force=limit)
            for record in records:
                recorder(record)
        assert recorder.force_scale == pytest.approx(max(min(peak, limit), FORCE_SCALE_FLOOR * limit))
        with open(path, "rb") as handle:
            scenes = [json.loads(m.data) for _, _, m in make_reader(handle).iter_messages(topics=["/robot/scene"])]
        cubes = [s["entities"][0]["cubes"] for s in scenes if s["entities"][0]["id"] == "carriages"]
        reds = [[c["color"]["r"] for c in step] for step in cubes]
        assert max(map(max, reds)) == 1.0  # the peak (or the limit) is full red
        last = np.abs(records[-1].applied) / recorder.force_scale
        np.testing.assert_allclose(reds[-1], np.minimum(last, 1.0), rtol=1e-12)
