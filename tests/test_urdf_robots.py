"""`load_urdf` reads a URDF as a tree: every fixed-base arm of example-robot-data loads, with the
URDF's own limits on its actuators, and bad inputs fail naming what is wrong."""

from __future__ import annotations

import re
import warnings
import xml.etree.ElementTree as ET
from pathlib import Path

import mujoco
import numpy as np
import pytest

from mppi_gym.robots import find_package, load_urdf

# The fixed-base arms (and hands) of example-robot-data: (file under robots/, ee_link, options).
# Each needs what its entry passes: finger_edu and the Allegro hands ship inertias MuJoCo rejects
# (a zero principal moment; A + B < C), and say so unless fix_inertia=True.
ARMS = [
    ("ur_description/urdf/ur3_robot.urdf", "tool0", {}),
    ("ur_description/urdf/ur3_joint_limited_robot.urdf", "tool0", {}),
    ("ur_description/urdf/ur3_gripper.urdf", "tool0", {}),
    ("ur_description/urdf/ur5_robot.urdf", "tool0", {}),
    ("ur_description/urdf/ur5_joint_limited_robot.urdf", "tool0", {}),
    ("ur_description/urdf/ur5_gripper.urdf", "tool0", {}),
    ("ur_description/urdf/ur10_robot.urdf", "tool0", {}),
    ("ur_description/urdf/ur10_joint_limited_robot.urdf", "tool0", {}),
    ("panda_description/urdf/panda.urdf", "panda_hand_tcp", {}),
    ("panda_description/urdf/panda_collision.urdf", "panda_hand_tcp", {}),
    ("kinova_description/robots/kinova.urdf", "j2s6s200_end_effector", {}),  # COLLADA collision
    ("xarm_description/urdf/xarm7.urdf", "link_eef", {}),
    ("z1_description/urdf/z1.urdf", "gripperMover", {}),
    ("so_arm_description/urdf/so100.urdf", "jaw", {}),
    ("so_arm_description/urdf/so101.urdf", "gripper_frame_link", {}),
    ("double_pendulum_description/urdf/double_pendulum.urdf", "link2", {}),
    ("double_pendulum_description/urdf/double_pendulum_continuous.urdf", "link2", {}),
    ("double_pendulum_description/urdf/double_pendulum_simple.urdf", "link3", {}),
    ("asr_twodof_description/urdf/TwoDofs.urdf", "Tip", {}),
    ("finger_edu_description/robots/finger_edu.urdf", "finger_tip_link", {"fix_inertia": True}),
    ("talos_data/robots/talos_left_arm.urdf", "gripper_left_fingertip_1_link", {}),
    ("baxter_description/urdf/baxter.urdf", "left_gripper", {}),  # two arms on a fixed torso
    ("allegro_hand_description/urdf/allegro_right_hand.urdf", "link_3.0_tip",
     {"fix_inertia": True}),
    ("allegro_hand_description/urdf/allegro_left_hand.urdf", "link_3.0_tip",
     {"fix_inertia": True}),
]
# Left out, each file of example-robot-data 6.0.0 that is not above:
# - ur_description/urdf/ur3.urdf: an empty <robot> (a xacro stub); load_urdf refuses it (below).
# - floating-base robots, which a URDF cannot mark as such (their root link would be bolted to
#   the world): the legged a1, anymal (b, c, with kinova arm), b1 (with z1 arm), bolt, go1,
#   go2, hyq, laikago, quadruped, solo, solo12; the humanoids alex (3 files), alexander, g1 (2),
#   human, icub (2), romeo (3), simple_humanoid (2), talos full/reduced (5); centauro; the
#   flying iris (2), hector quadrotor, borinot and hextilt flying arms.
# - mobile manipulators: pr2, tiago (3 files), tiago_pro (wheeled bases).
# Several of those do load; others need fix_inertia, or have Y_UP COLLADA collision meshes
# (tiago, icub, borinot, hextilt), a <mimic> of a joint that does not exist (alex_psyonic_hands),
# an STL over MuJoCo's 200000 faces (simple_humanoid), or massless moving links (human, romeo).

MOVING = ("revolute", "continuous", "prismatic")


@pytest.fixture(scope="module")
def robots() -> Path:
    try:
        return find_package("example-robot-data") / "robots"
    except FileNotFoundError:
        pytest.skip("example-robot-data is not installed (pip install -e '.[urdf]')")


def urdf_joints(path: Path) -> dict[str, dict]:
    """The robot's joints as the URDF states them: top-level <robot><joint> elements only."""
    joints = {}
    for joint in ET.parse(path).getroot().findall("joint"):
        limit = joint.find("limit")
        mimic = joint.find("mimic")
        def get(attr: str, limit=limit) -> float:
            return float(limit.get(attr, 0)) if limit is not None else 0.0
        joints[joint.get("name")] = {
            "type": joint.get("type"),
            "lower": get("lower"), "upper": get("upper"),
            "effort": get("effort"), "velocity": get("velocity"),
            "mimic": mimic.get("joint") if mimic is not None else None,
        }
    return joints


def load(path: Path, **options) -> tuple[mujoco.MjSpec, list[str]]:
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        spec = load_urdf(path, **options)
    return spec, [str(w.message) for w in caught]


@pytest.mark.parametrize(("file", "ee_link", "options"), ARMS, ids=[Path(a[0]).stem for a in ARMS])
def test_fixed_base_arm_loads_with_the_urdf_limits(robots, file, ee_link, options):
    path = robots / file
    spec, warned = load(path, ee_link=ee_link, **options)
    model = spec.compile()
    stated = urdf_joints(path)
    moving = {n: j for n, j in stated.items() if j["type"] in MOVING}
    driven = [n for n, j in moving.items() if j["mimic"] is None]
    # one actuator per driven joint, in the tree's (qpos) order rather than the file's
    assert sorted(model.actuator(i).name for i in range(model.nu)) == sorted(driven)
    assert (np.diff(model.actuator_trnid[:, 0]) > 0).all()
    assert sorted(model.joint(i).name for i in range(model.njnt)) == sorted(moving)
    for name in driven:
        act, joint = model.actuator(name), stated[name]
        if joint["velocity"] > 0:
            assert act.ctrllimited, name
            np.testing.assert_allclose(act.ctrlrange, [-joint["velocity"], joint["velocity"]])
        else:  # none given (or 0): unbounded, and a warning names the joint
            assert not act.ctrllimited, name
            assert any(f"joint {name!r}" in w and "no <limit velocity>" in w for w in warned)
        if joint["effort"] > 0:
            np.testing.assert_allclose(act.forcerange, [-joint["effort"], joint["effort"]])
        assert act.gainprm[0] > 0
    for name, joint in moving.items():
        mj = model.joint(name)
        ranged = joint["type"] != "continuous" and joint["lower"] < joint["upper"]
        assert bool(model.jnt_limited[mj.id]) == ranged, name
        if ranged:
            np.testing.assert_allclose(mj.range, [joint["lower"], joint["upper"]])
    followers = {n for n, j in moving.items() if j["mimic"] is not None}
    eq_joints = {model.joint(model.eq_obj1id[i]).name for i in range(model.neq)
                 if model.eq_type[i] == mujoco.mjtEq.mjEQ_JOINT}
    assert eq_joints == followers
    # only <link><collision> meshes are files MuJoCo reads: no gazebo plugin, no visual
    collision_files = {Path(m.get("filename")).name for m in ET.parse(path).getroot().iterfind(
        "link/collision/geometry/mesh")}
    assert {Path(m.file).name for m in spec.meshes if m.file} <= collision_files
    assert model.site("ee").bodyid == model.body(ee_link).id
    data = mujoco.MjData(model)
    mujoco.mj_step(model, data, nstep=5)
    assert np.isfinite(data.qpos).all()


def test_kinova_collision_meshes_are_its_collada_files_and_continuous_joints_unranged(robots):
    spec, _ = load(robots / "kinova_description/robots/kinova.urdf", ee_link="j2s6s200_link_6")
    model = spec.compile()
    meshes = [g for g in range(model.ngeom) if model.geom_type[g] == mujoco.mjtGeom.mjGEOM_MESH]
    assert len(meshes) == 11  # one hull per <collision> mesh, from the .dae vertices
    arm = model.geom_aabb[model.body("j2s6s200_link_2").geomadr[0], 3:]
    assert 0.2 < 2 * arm.max() < 0.6  # the 0.41 m upper arm with its joint housings
    # the URDF gives continuous joints lower/upper = +-2 pi, which URDF ignores
    for i in (1, 4, 6):
        assert not model.jnt_limited[model.joint(f"j2s6s200_joint_{i}").id]
    assert model.jnt_limited[model.joint("j2s6s200_joint_2").id]


def test_torque_actuation_takes_the_effort_limits(robots):
    path = robots / "ur_description/urdf/ur5_robot.urdf"
    model = load_urdf(path, ee_link="tool0", actuation="torque").compile()
    for name, joint in urdf_joints(path).items():
        if joint["type"] in MOVING:
            np.testing.assert_allclose(model.actuator(name).ctrlrange,
                                       [-joint["effort"], joint["effort"]])


def test_empty_robot_of_example_robot_data_is_refused(robots):
    with pytest.raises(ValueError, match=r"ur3\.urdf' has no <link>"):
        load_urdf(robots / "ur_description/urdf/ur3.urdf", ee_link="tool0")
    with pytest.raises(ValueError, match=r"ee_link 'world' is not a link .* its world body"):
        load_urdf(robots / "ur_description/urdf/ur5_robot.urdf", ee_link="world")


def test_invalid_inertia_is_named_and_fixed_on_request(robots):
    path = robots / "finger_edu_description/robots/finger_edu.urdf"
    with pytest.raises(ValueError, match=r"link 'finger_lower_link'.*\n.*fix_inertia=True"):
        load_urdf(path, ee_link="finger_tip_link")
    with pytest.warns(UserWarning, match="fix_inertia changed link 'finger_lower_link'"):
        model = load_urdf(path, ee_link="finger_tip_link", fix_inertia=True).compile()
    inertia = model.body_inertia[model.body("finger_lower_link").id]
    assert (inertia > 0).all()
    assert np.sort(inertia)[-1] == pytest.approx(1.2e-4, rel=1e-3)  # the big moments are kept


# --- small URDFs: the two bugs, and each kind of bad input ----------------------------------

INERTIAL = ('<inertial><mass value="1"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" '
            'iyz="0" izz="0.01"/></inertial>')


def write(tmp_path: Path, body: str, name: str = "robot.urdf") -> Path:
    path = tmp_path / name
    path.write_text(f'<robot name="r">{body}</robot>')
    return path


def arm(joint_type: str = "revolute", limit: str = 'effort="5" velocity="2" lower="-1" upper="1"',
        collision: str = '<box size="0.1 0.1 0.1"/>', extra: str = "") -> str:
    """``base`` -- joint ``j`` -- ``tool``, plus ``extra`` elements."""
    return (f'<link name="base"/><link name="tool">{INERTIAL}<collision><geometry>{collision}'
            f'</geometry></collision></link><joint name="j" type="{joint_type}">'
            f'<parent link="base"/><child link="tool"/><axis xyz="0 0 1"/><limit {limit}/>'
            f"</joint>{extra}")


def test_gazebo_plugin_filename_is_not_a_mesh(tmp_path):
    gazebo = ('<gazebo><plugin filename="libgazebo_ros_control.so" name="ros_control">'
              "<robotNamespace>/</robotNamespace></plugin></gazebo>"
              '<gazebo reference="tool"><sensor type="camera"><plugin name="cam" '
              'filename="libgazebo_ros_camera.so"/></sensor></gazebo>')
    spec, warned = load(write(tmp_path, arm(extra=gazebo)), ee_link="tool")
    model = spec.compile()
    assert model.nu == 1 and model.nmesh == 0 and not warned


def test_transmission_joint_does_not_erase_the_joint_limits(tmp_path):
    transmission = ('<transmission name="t"><type>transmission_interface/SimpleTransmission'
                    '</type><joint name="j"><hardwareInterface>hardware_interface/'
                    'PositionJointInterface</hardwareInterface></joint><actuator name="m">'
                    "<mechanicalReduction>1</mechanicalReduction></actuator></transmission>")
    spec, warned = load(write(tmp_path, arm(extra=transmission)), ee_link="tool")
    model = spec.compile()
    assert not warned
    assert model.actuator("j").ctrllimited
    np.testing.assert_allclose(model.actuator("j").ctrlrange, [-2, 2])
    np.testing.assert_allclose(model.actuator("j").forcerange, [-5, 5])


def test_visual_collada_is_dropped_and_a_robot_without_collision_warns(tmp_path):
    visual = '<visual><geometry><mesh filename="package://nowhere/v.dae"/></geometry></visual>'
    body = arm().replace("<collision>", visual + "<collision>")
    spec, warned = load(write(tmp_path, body), ee_link="tool")
    assert spec.compile().ngeom == 1 and not warned
    bare = (f'<link name="base"/><link name="tool">{INERTIAL}{visual}</link>'
            '<joint name="j" type="continuous"><parent link="base"/><child link="tool"/>'
            '<limit effort="1" velocity="1"/></joint>')
    with pytest.warns(UserWarning, match="has no <collision> geometry"):
        assert load_urdf(write(tmp_path, bare), ee_link="tool").compile().ngeom == 0


def test_collada_collision_mesh_is_read_with_its_transforms(tmp_path):
    cube = np.array([[x, y, z] for x in (0, 1) for y in (0, 1) for z in (0, 1)], float)
    dae = tmp_path / "cube.dae"
    dae.write_text(
        '<COLLADA xmlns="http://www.collada.org/2005/11/COLLADASchema" version="1.4.1">'
        '<asset><unit name="centimeter" meter="0.01"/><up_axis>Z_UP</up_axis></asset>'
        '<library_geometries><geometry id="g"><mesh><source id="p"><float_array id="pa" '
        f'count="24">{" ".join(map(str, cube.ravel()))}</float_array><technique_common>'
        '<accessor source="#pa" count="8" stride="3"/></technique_common></source>'
        '<vertices id="v"><input semantic="POSITION" source="#p"/></vertices></mesh></geometry>'
        '</library_geometries><library_visual_scenes><visual_scene id="s"><node id="n">'
        '<translate>10 0 0</translate><scale>2 2 2</scale><instance_geometry url="#g"/>'
        '</node></visual_scene></library_visual_scenes><scene><instance_visual_scene url="#s"/>'
        "</scene></COLLADA>"
    )
    model = load_urdf(write(tmp_path, arm(collision='<mesh filename="cube.dae"/>')),
                      ee_link="tool").compile()
    # cm, scaled by 2 then moved by 10 cm: the cube spans x 0.10..0.12, y and z 0..0.02 [m]
    lo, hi = _mesh_bounds(model, 0)
    np.testing.assert_allclose(lo, [0.10, 0, 0], atol=1e-9)
    np.testing.assert_allclose(hi, [0.12, 0.02, 0.02], atol=1e-9)
    dae.write_text(dae.read_text().replace("Z_UP", "Y_UP"))
    with pytest.raises(ValueError, match=r"cube\.dae.*up_axis is Y_UP.*convert it to STL or OBJ"):
        load_urdf(tmp_path / "robot.urdf", ee_link="tool")
    dae.write_text("<mesh/>")
    with pytest.raises(ValueError, match=r"links \['tool'\].*cube\.dae.*expected <COLLADA>"):
        load_urdf(tmp_path / "robot.urdf", ee_link="tool")


def _mesh_bounds(model: mujoco.MjModel, geom: int) -> tuple[np.ndarray, np.ndarray]:
    """Lower and upper corner of a mesh geom's vertices in its body's frame."""
    mesh = model.geom_dataid[geom]
    start, count = model.mesh_vertadr[mesh], model.mesh_vertnum[mesh]
    rot = np.zeros(9)
    mujoco.mju_quat2Mat(rot, model.geom_quat[geom])
    points = model.mesh_vert[start:start + count] @ rot.reshape(3, 3).T + model.geom_pos[geom]
    return points.min(axis=0), points.max(axis=0)


def test_mesh_files_of_one_stem_keep_their_own_shapes(tmp_path):
    for folder, size in (("a", 0.05), ("b", 0.2)):
        (tmp_path / folder).mkdir()
        _write_tetrahedron_stl(tmp_path / folder / "part.stl", size)
    body = arm(collision='<mesh filename="a/part.stl"/>').replace(
        "</link><joint", '</link><link name="tip">' + INERTIAL + '<collision><geometry>'
        '<mesh filename="b/part.stl"/></geometry></collision></link><joint', 1)
    body += ('<joint name="k" type="fixed"><parent link="tool"/><child link="tip"/>'
             '<origin xyz="0 0 0.3"/></joint>')
    model = load_urdf(write(tmp_path, body), ee_link="tip").compile()
    sizes = [_mesh_bounds(model, g)[1].max() for g in range(model.ngeom)]
    np.testing.assert_allclose(sizes, [0.05, 0.2], rtol=1e-6)


def test_joint_kinds_are_read_as_urdf_defines_them(tmp_path):
    # continuous: lower/upper ignored; revolute with lower = upper: no range, with a warning
    model = load_urdf(write(tmp_path, arm("continuous")), ee_link="tool").compile()
    assert not model.jnt_limited[0] and model.actuator("j").ctrllimited
    with pytest.warns(UserWarning, match=r"joints \['j'\] have <limit lower> = upper"):
        load_urdf(write(tmp_path, arm(limit='effort="1" velocity="1"')), ee_link="tool")
    # a mimic on a fixed joint does nothing and says so; on a moving joint it is an equality
    mimic = (f'<link name="tip">{INERTIAL}</link><joint name="m" type="fixed"><parent '
             'link="tool"/><child link="tip"/><mimic joint="j"/></joint>')
    with pytest.warns(UserWarning, match=r"<mimic> of fixed joints \['m'\] is ignored"):
        load_urdf(write(tmp_path, arm(extra=mimic)), ee_link="tool")
    moving = mimic.replace('type="fixed"', 'type="prismatic"').replace(
        "<mimic", '<limit effort="1" velocity="1" lower="0" upper="0.1"/><mimic')
    model = load_urdf(write(tmp_path, arm(extra=moving)), ee_link="tool").compile()
    assert [model.actuator(i).name for i in range(model.nu)] == ["j"] and model.neq == 1


@pytest.mark.parametrize(
    ("body", "match"),
    [
        (arm("floating"), r"joint 'j' is floating; load_urdf builds fixed-base robots"),
        (arm("planar"), r"joint 'j' is planar"),
        (arm("ball"), r"joint 'j' has type 'ball', not one of"),
        (arm().replace('<limit effort="5" velocity="2" lower="-1" upper="1"/>', ""),
         r"revolute joint 'j' has no <limit>"),
        (arm(limit='effort="5" velocity="fast"'), r"joint 'j' has <limit velocity='fast'>"),
        (arm(limit='effort="5" velocity="1" lower="1" upper="-1"'), r"lower=1.0> above"),
        (arm(extra='<link name="loose"/>'), r"links \['base', 'loose'\] have no parent joint"),
        (arm().replace('<link name="base"/>', '<link name="base"/><link name="base"/>'),
         r"link names \['base'\] are used more than once"),
        (arm(extra='<joint name="k" type="fixed"><parent link="base"/><child link="tool"/>'
                   "</joint>"), r"link 'tool' is the child of two joints"),
        (arm(extra='<link name="x"/><link name="y"/><joint name="k" type="fixed"><parent '
                   'link="x"/><child link="y"/></joint><joint name="l" type="fixed"><parent '
                   'link="y"/><child link="x"/></joint>'), r"form a loop"),
        (arm(extra='<link name="tip"/><joint name="k" type="revolute"><parent link="tool"/>'
                   '<child link="tip"/><limit effort="1" velocity="1"/><mimic joint="q"/>'
                   "</joint>"), r"joint 'k' has <mimic joint='q'>, which is not a joint"),
        (arm(extra='<link name="tip"/><joint name="k" type="revolute"><parent link="tool"/>'
                   '<child link="tip"/><limit effort="1" velocity="1"/><mimic joint="f"/>'
                   '</joint><link name="x"/><joint name="f" type="fixed"><parent link="tool"/>'
                   '<child link="x"/></joint>'), r"joint 'k' mimics 'f', a fixed joint"),
        (arm(collision='<mesh filename="m.stl" scale="1 2"/>'), r"scale='1 2'.*three numbers"),
        (arm().replace('ixy="0" ', ""), r"MuJoCo could not read URDF .*'ixy'"),
        ('<link name="base"/>'.replace("base", "a") + "<joint/>", r"a <joint> has no name"),
    ],
    ids=["floating", "planar", "ball", "no-limit", "nan-velocity", "lower>upper", "two-roots",
         "repeated-link", "two-parents", "loop", "mimic-unknown", "mimic-fixed", "bad-scale",
         "no-ixy", "nameless-joint"],
)
def test_bad_robot_raises_naming_the_value(tmp_path, body, match):
    if "m.stl" in body:
        _write_tetrahedron_stl(tmp_path / "m.stl", 0.05)
    with pytest.raises(ValueError, match=match):
        load_urdf(write(tmp_path, body), ee_link="tool")


def test_bad_files_raise_naming_the_value(tmp_path):
    with pytest.raises(ValueError, match=r"malformed URDF .*broken\.urdf"):
        load_urdf(write(tmp_path, "<link name='a'>", "broken.urdf"), ee_link="a")
    (tmp_path / "model.xml").write_text("<mujoco/>")
    with pytest.raises(ValueError, match=r"model\.xml' is not a URDF: root element <mujoco>"):
        load_urdf(tmp_path / "model.xml", ee_link="a")
    with pytest.raises(ValueError, match=r"empty\.urdf' has no <link>"):
        load_urdf(write(tmp_path, "", "empty.urdf"), ee_link="a")
    with pytest.raises(FileNotFoundError, match=r"URDF file not found: .*absent\.urdf"):
        load_urdf(tmp_path / "absent.urdf", ee_link="a")
    missing = write(tmp_path, arm(collision='<mesh filename="meshes/gone.stl"/>'))
    with pytest.raises(FileNotFoundError,
                       match=r"mesh 'meshes/gone\.stl' not found at '.*meshes/gone\.stl'"):
        load_urdf(missing, ee_link="tool")
    unknown = write(tmp_path, arm(collision='<mesh filename="package://no_such_pkg/m.stl"/>'))
    with pytest.raises(FileNotFoundError, match=re.escape(
            "cannot resolve 'package://no_such_pkg/m.stl': package 'no_such_pkg' not found")):
        load_urdf(unknown, ee_link="tool")
    with pytest.raises(FileNotFoundError, match=r"package_dirs\['no_such_pkg'\] = .* is not a"):
        load_urdf(unknown, ee_link="tool", package_dirs={"no_such_pkg": tmp_path / "nope"})
    (tmp_path / "m.ply").write_text("ply\n")
    with pytest.raises(ValueError, match=r"(?s)m\.ply.*convert that file to STL or OBJ"):
        load_urdf(write(tmp_path, arm(collision='<mesh filename="m.ply"/>')), ee_link="tool")


def test_package_paths_with_three_slashes_resolve(tmp_path):
    (tmp_path / "pkg").mkdir()
    _write_tetrahedron_stl(tmp_path / "pkg" / "m.stl", 0.05)
    urdf = write(tmp_path, arm(collision='<mesh filename="package:///pkg/m.stl"/>'))
    model = load_urdf(urdf, ee_link="tool", package_dirs={"pkg": tmp_path / "pkg"}).compile()
    assert model.nmesh == 1


def _write_tetrahedron_stl(path: Path, size: float) -> None:
    """A binary STL tetrahedron with edges of ``size`` along the axes."""
    v = np.array([[0, 0, 0], [size, 0, 0], [0, size, 0], [0, 0, size]], dtype=np.float32)
    faces = [(0, 2, 1), (0, 1, 3), (0, 3, 2), (1, 2, 3)]
    record = np.dtype([("normal", "<f4", 3), ("vertices", "<f4", (3, 3)), ("attr", "<u2")])
    table = np.zeros(len(faces), dtype=record)
    for i, (a, b, c) in enumerate(faces):
        table[i]["normal"] = np.cross(v[b] - v[a], v[c] - v[a])
        table[i]["vertices"] = v[[a, b, c]]
    path.write_bytes(b"\0" * 80 + np.uint32(len(faces)).tobytes() + table.tobytes())


def test_a_link_with_collision_but_no_inertial_is_refused_by_name(tmp_path):
    """MuJoCo's importer gave such a link the mass of its collision box at 1000 kg/m^3 (3 kg
    for 0.1 x 0.1 x 0.3 m) without a word (issue 31)."""
    box = '<collision><geometry><box size="0.1 0.1 0.3"/></geometry></collision>'
    body = arm(extra=f'<link name="tip">{box}</link><joint name="k" type="fixed"><parent '
                     'link="tool"/><child link="tip"/></joint>')
    with pytest.raises(ValueError, match=r"links \['tip'\] have <collision> geometry but no "
                                         r"<inertial>.*Give each an <inertial>"):
        load_urdf(write(tmp_path, body), ee_link="tool")
    # Asked for on purpose, MuJoCo's rule applies: the box's volume at water's density.
    chosen = body + '<mujoco><compiler inertiafromgeom="auto"/></mujoco>'
    model = load_urdf(write(tmp_path, chosen), ee_link="tool").compile()
    assert model.body("tip").mass[0] == pytest.approx(3.0)
    assert model.body("tool").mass[0] == pytest.approx(1.0)  # its own <inertial> is kept
    # A link with neither collision nor inertial (a tool frame) stays massless and loads.
    frame = arm(extra='<link name="tcp"/><joint name="k" type="fixed"><parent link="tool"/>'
                      '<child link="tcp"/></joint>')
    assert load_urdf(write(tmp_path, frame), ee_link="tcp").compile().body("tcp").mass[0] == 0
