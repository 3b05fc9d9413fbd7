"""The Foxglove scene messages and the Foxglove layout's references to logged fields."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from support.runlog import (
    ARM,
    MAX_FORCE,
    ROOT,
    STROKE,
    A,
    B,
    validate,
)

from gpcbench.log import TOPICS, scene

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


def test_layout_refers_to_logged_fields():
    layout = json.loads((ROOT / "configs" / "foxglove" / "layout.json").read_text())
    panels = list(_panels(layout["content"]))
    three_d = next(p for p in panels if p["panelType"] == "ThreeDee")["config"]
    assert three_d["followTf"] == "world"
    assert all(three_d["topics"][t]["visible"] for t in ("/robot/scene", "/tf"))
    # phi 90 deg and theta 0: the camera is on -y looking along +y at the x-z plane.
    assert (three_d["cameraState"]["phi"], three_d["cameraState"]["thetaOffset"]) == (90, 0)
    paths = [
        p[key]
        for panel in panels
        if panel["panelType"] == "Plot"
        for p in panel["config"]["paths"]
        for key in ("value", "xValuePath")
        if key in p
    ]
    for message_path in paths:
        topic = next(
            t for t in sorted(TOPICS, key=len, reverse=True) if message_path.startswith(t + ".")
        )
        schema = TOPICS[topic].schema
        for part in message_path[len(topic) + 1 :].replace("[", ".[").split("."):
            schema = schema["items"] if part.startswith("[") else schema["properties"][part]
        assert "number" in schema["type"], message_path
    for needed in (
        "/tracking/error.position",
        "/tracking/error.rotation",
        "/tracking/error.ex",
        "/tracking/error.ez",
        "/controller/stats.cost",
        "/controller/stats.step_time_us",
        *(f"/control/drive_force.applied[{i}]" for i in range(4)),
    ):
        assert needed in paths
