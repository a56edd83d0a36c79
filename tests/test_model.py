"""The MJCF vehicle and scene: masses, names, keyframe, geoms (Menagerie-style model tests)."""

import mujoco
import numpy as np
import pytest

from perch_gym.params import ASSETS_DIR, GRAVITY, RotorParams

VEHICLE = str(ASSETS_DIR / "quadrotor.xml")
SCENE = str(ASSETS_DIR / "scene.xml")


@pytest.fixture(scope="module")
def model():
    return mujoco.MjModel.from_xml_path(SCENE)


def test_mass_and_inertia_match_physics_table(model):
    body = model.body("quadrotor")
    # The point of the test: the model file holds the paper's mass and the physics table's inertia.
    assert model.body_subtreemass[body.id] == pytest.approx(1.131, abs=1e-9)  # paper: 1.131 kg
    np.testing.assert_allclose(model.body_inertia[body.id], [0.0065, 0.0065, 0.012], rtol=1e-9)  # estimate


def test_named_parts_are_what_the_code_takes_them_for(model):
    """The names perch_gym.sim looks up: what each part is, where it hangs, how many.

    Checked against quadrotor.xml and scene.xml as written.
    """
    world, vehicle, board = 0, model.body("quadrotor").id, model.body("board").id
    # The vehicle: a free body of the world, one free joint.
    assert model.body_parentid[vehicle] == world and model.body_jntnum[vehicle] == 1
    assert model.jnt_type[model.body_jntadr[vehicle]] == mujoco.mjtJoint.mjJNT_FREE
    # Four rotor sites on the vehicle, axis along body +z (identity frame), the thrust and spin
    # actuators on them.
    names = [model.site(i).name for i in range(model.nsite)]
    assert sorted(n for n in names if n.startswith("rotor") and not n.endswith("_down")) == [
        f"rotor{i}" for i in range(4)
    ]
    for i in range(4):
        site = model.site(f"rotor{i}")
        assert site.bodyid[0] == vehicle
        np.testing.assert_array_equal(site.quat, [1.0, 0.0, 0.0, 0.0])
        for actuator in (f"thrust{i}", f"spin{i}"):
            assert model.actuator(actuator).trntype[0] == mujoco.mjtTrn.mjTRN_SITE
            assert model.actuator(actuator).trnid[0] == site.id
    # Four guard pads: colliding boxes of the vehicle, 24 x 24 mm (params: "four 24 x 24 mm pads"),
    # condim 4 (sliding and torsional friction), as the pad class sets.
    guards = [
        g for g in range(model.ngeom) if model.geom(g).name.startswith("guard") and model.geom_contype[g]
    ]
    assert [model.geom(g).name for g in guards] == [f"guard{i}" for i in range(4)]
    for g in guards:
        assert model.geom_type[g] == mujoco.mjtGeom.mjGEOM_BOX and model.geom_bodyid[g] == vehicle
        np.testing.assert_allclose(model.geom_size[g, :2], [0.012, 0.012])
        assert model.geom_condim[g] == 4
    # The board: a colliding box on a mocap body of the world (posed at every reset, no joint).
    geom = model.geom("board")
    assert geom.type[0] == mujoco.mjtGeom.mjGEOM_BOX and geom.bodyid[0] == board and geom.contype[0] > 0
    assert model.body_parentid[board] == world and model.body_jntnum[board] == 0
    assert model.body_mocapid[board] == 0 and model.nmocap == 1


def test_rotor_geometry(model):
    body = model.body("quadrotor").id
    xy = model.site_pos[[model.site(f"rotor{i}").id for i in range(4)], :2] - model.body_ipos[body, :2]
    np.testing.assert_allclose(np.linalg.norm(xy, axis=1), 0.14, rtol=1e-2)  # arm, docs/physics.md
    # X layout, counter-clockwise from front-left.
    assert np.all(np.sign(xy) == [[1, 1], [-1, 1], [-1, -1], [1, -1]])
    disk = model.geom_size[model.geom("prop0_visual").id, 0]
    assert disk == pytest.approx(RotorParams().prop_radius_m)


def test_guard_pads_on_top_at_guard_gap(model):
    rotor_z = model.site_pos[model.site("rotor0").id, 2]
    # The point of the test: the model file holds the calibrated h_g, 10.9 mm
    # (docs/calibration/calibration.md; ContactParams.guard_gap_m=None means "as built").
    guard_gap_m = 0.0109
    for i in range(4):
        g = model.geom(f"guard{i}").id
        top = model.geom_pos[g, 2] + model.geom_size[g, 2]
        assert top - rotor_z == pytest.approx(guard_gap_m, abs=1e-9)
    # The pads are the highest collision geoms: nothing else meets a flat board first.
    body = model.body("quadrotor").id
    for g in np.flatnonzero((model.geom_bodyid == body) & (model.geom_contype > 0)):
        if not model.geom(g).name.startswith("guard"):
            assert model.geom_pos[g, 2] + _half_height(model, g) < rotor_z + guard_gap_m


def _half_height(model, g):
    """Vertical half-extent of an upright box/cylinder or a horizontal capsule."""
    kind, size = model.geom_type[g], model.geom_size[g]
    if kind == mujoco.mjtGeom.mjGEOM_BOX:
        return size[2]
    if kind == mujoco.mjtGeom.mjGEOM_CYLINDER:
        return size[1]
    return size[0]


def test_visual_and_collision_geoms_are_distinct(model):
    body = model.body("quadrotor").id
    geoms = np.flatnonzero(model.geom_bodyid == body)
    visual = [g for g in geoms if model.geom_contype[g] == 0 and model.geom_conaffinity[g] == 0]
    collision = [g for g in geoms if g not in visual]
    assert visual and collision
    assert all(model.geom_group[g] == 2 for g in visual)
    assert all(model.geom_group[g] == 3 for g in collision)


def test_hover_keyframe_thrust_equals_weight(model):
    key = model.key("hover").id
    thrust = model.key_ctrl[key, :4].sum()
    assert thrust == pytest.approx(model.body_subtreemass[model.body("quadrotor").id] * GRAVITY, rel=1e-4)
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, key)
    mujoco.mj_forward(model, data)
    assert abs(data.qacc[2]) < 1e-3 * GRAVITY


def test_vehicle_file_compiles_alone():
    model = mujoco.MjModel.from_xml_path(VEHICLE)
    assert model.nu == 8 and model.nsensor == 8
