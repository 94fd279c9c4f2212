"""The pybullet simulation: the camera's depth, and grasps that should and should not hold."""
import dataclasses

import numpy as np
import pytest

pytest.importorskip("pybullet")

from pairgrasp.perception.camera import KINECT_V1, depth_to_valid_points, transform_points
from pairgrasp.config import PlanParams
from pairgrasp.app.parallel import QUIET
from pairgrasp.sim.benchmark import Study, run_benchmark, wilson
from pairgrasp.sim.trial import execute, for_the_panda, run_trial
from pairgrasp.sim.world import (EXACT, STILL_MOVE, TIME_STEP, add_table, build_world, connect,
                                 footprint_width, pybullet, render, settle)
from pairgrasp.synthetic.scenes import look_at


def test_depth_conversion_puts_a_known_point_where_it_should_be():
    p, _ = pybullet()
    world = build_world("box", np.random.default_rng(0))        # 0.05 x 0.035 x 0.08 box
    try:
        T = look_at([0.0, 0.0, 0.7], [0.0, 0.0, 0.0], up=(0.0, 1.0, 0.0))   # straight down
        depth, _ = render(world.client, T, sensor=EXACT)
        # the image centre sees the table top (z = 0) 0.7 m away, or the box top 0.08 m higher
        centre = depth[240, 320]
        assert centre == pytest.approx(0.7 - 0.08, abs=0.002) or centre == pytest.approx(0.7, abs=0.002)
        pts = transform_points(T, depth_to_valid_points(depth, KINECT_V1))
        table = pts[np.abs(pts[:, 2]) < 0.003]
        top = pts[np.abs(pts[:, 2] - 0.08) < 0.003]
        assert len(table) > 10000 and len(top) > 500           # both planes come out at their heights
        box_pos = np.array(p.getBasePositionAndOrientation(world.obj, physicsClientId=world.client)[0])
        assert np.linalg.norm(top[:, :2].mean(axis=0) - box_pos[:2]) < 0.005
    finally:
        p.disconnect(world.client)


def test_settle_waits_for_rest_not_for_an_instant_of_zero_speed():
    """A ball thrown up is at zero speed at the top of its flight: settle goes on until it lies
    on the table and stays there (the camera must see where the fingers will find it)."""
    p, _ = pybullet()
    cid = connect()
    try:
        add_table(cid)
        shape = p.createCollisionShape(p.GEOM_SPHERE, radius=0.03, physicsClientId=cid)
        ball = p.createMultiBody(0.1, shape, basePosition=[0, 0, 0.3], physicsClientId=cid)
        p.changeDynamics(ball, -1, linearDamping=0.0, physicsClientId=cid)   # an exact apex
        apex = 101                      # steps: zero speed where a look at the speed once stopped
        p.resetBaseVelocity(ball, [0, 0, 9.81 * apex * TIME_STEP], physicsClientId=cid)
        assert settle(cid, ball)
        z0 = p.getBasePositionAndOrientation(ball, physicsClientId=cid)[0][2]
        assert z0 == pytest.approx(0.03, abs=0.002)              # on the table, not in the air
        for _ in range(240):
            p.stepSimulation(physicsClientId=cid)
        moved = abs(p.getBasePositionAndOrientation(ball, physicsClientId=cid)[0][2] - z0)
        assert moved < STILL_MOVE
        # a ball set rolling does not come to rest within the steps allowed
        p.resetBaseVelocity(ball, [0.05, 0, 0], [0, 0.05 / 0.03, 0], physicsClientId=cid)
        assert not settle(cid, ball, max_steps=240)
    finally:
        p.disconnect(cid)
    world = build_world("box", np.random.default_rng(0))       # a box comes to rest, and says so
    p.disconnect(world.client)
    assert world.at_rest


def test_a_trial_records_whether_its_object_came_to_rest(monkeypatch):
    """Trial.at_rest is the world's settle verdict: a box given one physics step to settle is
    still falling when the camera looks, and its trial says so; given the full budget, not."""
    from pairgrasp.sim import world as sim_world

    real = sim_world.settle
    monkeypatch.setattr(sim_world, "settle", lambda cid, bodies: real(cid, bodies, max_steps=1))
    hurried, _ = run_trial("box", 0, execute_grasp=False)
    assert hurried.to_dict()["at_rest"] is False
    monkeypatch.undo()
    settled, _ = run_trial("box", 0, execute_grasp=False)
    assert settled.to_dict()["at_rest"] is True


def _box_world(seed=0):
    """The 0.05 x 0.035 x 0.08 m box settled upright; its frame's origin is its bottom centre."""
    world = build_world("box", np.random.default_rng(seed))
    p, _ = pybullet()
    pos, orn = p.getBasePositionAndOrientation(world.obj, physicsClientId=world.client)
    R = np.array(p.getMatrixFromQuaternion(orn)).reshape(3, 3)
    return world, np.array(pos), R


def _pose(center, closing, approach):
    x = closing / np.linalg.norm(closing)
    z = approach - np.dot(approach, x) * x
    z /= np.linalg.norm(z)
    T = np.eye(4)
    T[:3, 0], T[:3, 1], T[:3, 2], T[:3, 3] = x, np.cross(z, x), z, center
    return T


def test_known_good_grasp_on_a_box_holds():
    p, _ = pybullet()
    world, pos, R = _box_world()
    try:
        # across the 0.035 m side through the centre, from above
        center = pos + R @ [0, 0, 0.04]
        T = _pose(center, R[:, 1], np.array([0.0, 0.0, -1.0]))
        outcome, detail = execute(world, PlanParams(), T)
        assert outcome == "success", detail
    finally:
        p.disconnect(world.client)


@pytest.mark.parametrize("case", ["edge", "too wide"])
def test_known_bad_grasps_fail(case):
    p, _ = pybullet()
    world, pos, R = _box_world()
    try:
        if case == "edge":       # the fingertips (tip_depth beyond the centre) barely reach the top
            center = pos + R @ [0.0, 0.0, 0.08 + PlanParams().gripper.tip_depth - 0.001]
            T = _pose(center, R[:, 1], np.array([0.0, 0.0, -1.0]))
        else:                    # across the 0.08 m height with an 0.085 m hand, from the side
            center = pos + R @ [0.0, 0.0, 0.04]
            T = _pose(center, R[:, 2], R[:, 0])
        outcome, _ = execute(world, PlanParams(), T)
        assert outcome != "success"
    finally:
        p.disconnect(world.client)


def test_same_seed_same_outcome():
    a, _ = run_trial("random:7", 3)
    b, _ = run_trial("random:7", 3)
    assert a.outcome == b.outcome and a.grasp == b.grasp and a.camera == b.camera


def test_small_benchmark_and_wilson():
    r = run_benchmark(Study(["box", "random:3"], 2, ["combined"], seed=1), spread=QUIET)
    row = r["summary"][0]
    # the report is the trials it ran: the same outcomes as the trials run one by one
    combined = PlanParams().replace(scoring={"strategy": "combined"})
    alone = [run_trial(name, seed, params=combined)[0].outcome
             for name, seed in (("box", 1), ("random:3", 2))]
    assert [t["outcome"] for t in r["trials"]] == alone
    assert row["trials"] == 2 and row["successes"] == alone.count("success")
    assert row["success_rate"] == alone.count("success") / 2
    assert row["wilson95"] == list(wilson(row["successes"], 2))
    assert sum(row["failures"].values()) == 2 - row["successes"]
    assert wilson(0, 10)[0] == 0.0 and wilson(10, 10)[1] == pytest.approx(1.0)
    lo, hi = wilson(90, 100)
    assert lo == pytest.approx(0.825, abs=0.002) and hi == pytest.approx(0.945, abs=0.002)


def test_arm_mode_grasps_a_box_and_reports_unreachable_poses():
    p, _ = pybullet()
    world, pos, R = _box_world()
    try:
        T = _pose(pos + R @ [0, 0, 0.04], R[:, 1], np.array([0.0, 0.0, -1.0]))
        outcome, detail = execute(world, PlanParams().replace(gripper={"name": "franka"}), T, mode="arm")
        assert outcome == "success", detail
    finally:
        p.disconnect(world.client)
    world, pos, R = _box_world()
    try:
        far = _pose(np.array([1.5, 0.0, 0.05]), np.array([0.0, 1.0, 0.0]), np.array([0.0, 0.0, -1.0]))
        outcome, detail = execute(world, PlanParams().replace(gripper={"name": "franka"}), far, mode="arm")
        assert outcome == "unreachable by IK" and "misses the pose" in detail
    finally:
        p.disconnect(world.client)


def test_reach_test_accepts_what_the_panda_reaches_and_nothing_else():
    from pairgrasp.sim.arm import Reach
    from pairgrasp.sim.path import stations

    reach = Reach(0.1, 0.2)
    try:
        down = np.eye(4)
        down[:3, :3] = np.diag([1.0, -1.0, -1.0])                 # approach straight down
        down[:3, 3] = [0.0, 0.0, 0.03]
        assert reach(down)                                          # on the table in front of it
        far = down.copy()
        far[:3, 3] = [0.9, 0.0, 0.03]                               # 1.45 m from its base
        assert not reach(far)
        low = down.copy()
        low[:3, :3] = np.diag([1.0, 1.0, 1.0])                      # from below the table
        assert not reach(low)
        assert reach.calls == 3 and reach.rejected == 2
        # the path it checks: pre-grasp 0.1 m back, the grasp, the lift and its two shake turns
        path = stations(down, 0.1, 0.2)
        assert len(path) == 5 and path[0][2, 3] == pytest.approx(0.13) and path[2][2, 3] == pytest.approx(0.23)
    finally:
        reach.close()


def test_the_arm_follows_the_joint_path_the_reach_test_accepted():
    """What the planner's Reach accepts, the Arm executes: the same turn of the grasp and the
    same joints at every waypoint (Reach once took one turn and the arm the other, whose shake
    then ran into the wrist's joint limit)."""
    from pairgrasp.config import GripperParams
    from pairgrasp.sim.arm import SEGMENTS, Arm, Reach, reachable_flip

    world, pos, R = _box_world()
    reach = Reach(0.1, 0.2)
    try:
        T = _pose(pos + R @ [0, 0, 0.04], R[:, 1], np.array([0.0, 0.0, -1.0]))
        flip, path = reachable_flip(reach._solve, T, 0.1, 0.2)
        arm = Arm(world.client, GripperParams(name="franka"), T, table=world.table)
        assert arm.flip == flip
        assert set(path) == {"pre"} | {s[0] for s in SEGMENTS}
        for name in path:
            assert np.allclose(arm.path[name], path[name], atol=1e-9)
    finally:
        reach.close()
        p, _ = pybullet()
        p.disconnect(world.client)


def test_arm_mode_plans_for_the_panda_hand_with_the_configured_pair_choices():
    from pairgrasp.config import GripperParams

    mine = PlanParams().replace(gripper={"min_width": 0.01, "width_margin": 0.2})
    g = for_the_panda(mine).gripper
    assert g.name == "franka" and g.max_opening == GripperParams.preset("franka").max_opening
    assert g.min_width == 0.01 and g.width_margin == 0.2


def test_conditions_vary_the_cell_and_each_gets_its_row():
    """--conditions: names parse (a bad one is named), the real hand differs from the described
    one by tip_error at the tip only, and the report has a row per condition with the worst named."""
    from pairgrasp.config import GripperParams
    from pairgrasp.sim.benchmark import run_benchmark, summary_table
    from pairgrasp.sim.cell import CONDITIONS, SWEEP, conditions

    assert [c.name for c in conditions("all")] == [c.name for c in SWEEP]
    assert set(CONDITIONS) - {c.name for c in SWEEP} == {"two-cameras", "hand-2mm", "hand+2mm",
                                                          "torsion-5mm", "friction-0.5-torsion-5mm",
                                                          "eased", "mu-0.5", "camera-high",
                                                          "camera-low", "camera-far",
                                                          "full-pads", "pads-15"}
    assert [c.name for c in conditions("described")] == ["nominal", "hand-2mm", "hand+2mm"]
    with pytest.raises(ValueError, match="unknown condition 'tips\\+5mm'"):
        conditions("nominal,tips+5mm")
    # a cell of the sweep with the second camera: the same cell otherwise
    two = conditions("all+two-cameras")
    assert [c.name for c in two[:2]] == ["two-cameras", "force-30N+two-cameras"]
    assert all(c.cameras == 2 for c in two)
    assert [dataclasses.replace(c, name="", cameras=1) for c in two] == \
        [dataclasses.replace(c, name="") for c in SWEEP]
    assert conditions("tips-10mm+two-cameras")[0].tip_error == -0.01
    # or eased: the same cell, its hand's moves starting and stopping at rest
    eased = conditions("all+eased")
    assert [c.name for c in eased[:4]] == ["eased", "force-30N+eased", "force-70N+eased",
                                           "friction-0.5+eased"]
    assert [dataclasses.replace(c, name="", eased=False) for c in eased] == \
        [dataclasses.replace(c, name="") for c in SWEEP]
    assert all(c.eased for c in eased) and not any(c.eased for c in SWEEP)
    with pytest.raises(ValueError, match="unknown condition 'eased\\+eased'"):
        conditions("eased+eased")
    with pytest.raises(ValueError, match="unknown condition 'two-cameras\\+two-cameras'"):
        conditions("two-cameras+two-cameras")
    g = GripperParams()
    longer = CONDITIONS["tips+10mm"].real_gripper(g)
    assert longer.tip_depth == pytest.approx(g.tip_depth + 0.01)
    assert longer.tip_depth - longer.finger_length == pytest.approx(g.tip_depth - g.finger_length)
    cells = conditions("nominal,friction-0.5")
    report = run_benchmark(Study(["box"], 1, ["combined"], seed=3, cells=tuple(cells)),
                           spread=QUIET)
    assert [r["condition"] for r in report["summary"]] == ["nominal", "friction-0.5"]
    assert [t["physics"]["lateral_friction"] for t in report["trials"]] == [0.8, 0.5]
    assert [t["physics"]["contact_friction"] for t in report["trials"]] == pytest.approx([0.64, 0.25])
    assert "worst condition for combined" in summary_table(report)
    # a condition's name longer than the column widens it: the strategies stay in one column
    long = dict(report, summary=[dict(r, condition=r["condition"] + "-torsion-5mm+two-cameras")
                                 for r in report["summary"]])
    header, *rows = summary_table(long).splitlines()[:3]
    assert [r.index(" combined ") + 1 for r in rows] == [header.index("strategy")] * 2


def test_the_camera_pose_cells_draw_the_camera_from_their_range_and_nominal_as_before():
    """camera-high / -low / -far put the camera (distance from the target, elevation above the
    table) in their own range, with the same draws of the seed; nominal's camera is the one the
    usual range always gave (0.5-0.8 m, 35-70 degrees)."""
    from pairgrasp.sim.cell import conditions
    from pairgrasp.sim.world import random_camera
    from pairgrasp.synthetic.scenes import camera_on_sphere

    target = np.array([0.01, -0.02, 0.04])
    cells = conditions("camera-poses")
    assert [c.name for c in cells] == ["nominal", "camera-high", "camera-low", "camera-far"]
    for seed in range(20):
        rng = np.random.default_rng(seed)
        d, e, a = rng.uniform(0.5, 0.8), np.radians(rng.uniform(35, 70)), rng.uniform(0, 2 * np.pi)
        assert np.array_equal(random_camera(np.random.default_rng(seed), target),
                              camera_on_sphere(target, d, e, a))
        for cell in cells:
            rng = np.random.default_rng(seed)
            T = random_camera(rng, target, cell.camera_distance, cell.camera_elevation)
            v = T[:3, 3] - target
            dist, elev = np.linalg.norm(v), np.degrees(np.arcsin(v[2] / np.linalg.norm(v)))
            lo, hi = cell.camera_distance or (0.5, 0.8)
            assert lo <= dist <= hi
            lo, hi = np.degrees(cell.camera_elevation) if cell.camera_elevation else (35, 70)
            assert lo - 1e-9 <= elev <= hi + 1e-9
            assert np.allclose(T[:3, :3] @ [0, 0, 1], -v / dist)      # it looks at the target
            assert rng.uniform() == np.random.default_rng(seed).uniform(size=4)[3]
    assert np.degrees(conditions("camera-high")[0].camera_elevation[0]) >= 70
    # and with a second camera (opposite, at the same distance and elevation)
    two = conditions("camera-low+two-cameras")[0]
    assert (two.cameras, two.camera_elevation) == (2, conditions("camera-low")[0].camera_elevation)


def test_a_torsion_cell_gives_the_pads_spinning_friction_and_the_sweep_none():
    from pairgrasp.sim.cell import CONDITIONS
    from pairgrasp.sim.hand import Hand

    p, _ = pybullet()
    world, pos, R = _box_world()
    try:
        T = _pose(pos + R @ [0.0, 0.0, 0.05], R[:, 1], np.array([0.0, 0.0, -1.0]))
        for name, spin, mu in (("nominal", 0.0, 0.8), ("torsion-5mm", 0.005, 0.8),
                               ("friction-0.5-torsion-5mm", 0.005, 0.5)):
            hand = Hand(world.client, PlanParams().gripper, T, cell=CONDITIONS[name])
            for j in sum(hand.finger_links, ()):          # each finger's links
                info = p.getDynamicsInfo(hand.body, j, physicsClientId=world.client)
                assert (info[1], info[7]) == pytest.approx((mu, spin))
            p.removeBody(hand.body, physicsClientId=world.client)
    finally:
        p.disconnect(world.client)


def test_pybullet_keeps_16_shapes_of_a_compound_and_the_pads_have_every_sphere():
    """pybullet's createCollisionShapeArray keeps the first 16 shapes of a compound: a finger of
    one compound (a box and 21 pad spheres) has 15 of its spheres, the last row across the pad's
    width but one missing (the cell pads-15, sessions 6-34). The hand puts the rest on a fixed
    child link of each finger: all 21 spheres, each where the grid puts it, touched as the
    finger's, and the fingers still close as one."""
    from pairgrasp.sim.cell import CONDITIONS
    from pairgrasp.sim.hand import MAX_COMPOUND, PAD_GRID, Hand, _pad_spheres

    g = PlanParams().gripper
    half = [g.finger_width / 2, g.finger_thickness / 2, g.finger_length / 2]
    fz = g.tip_depth - g.finger_length / 2
    p, _ = pybullet()
    world, pos, R = _box_world()
    try:
        probe = p.createCollisionShapeArray([p.GEOM_SPHERE] * 20, radii=[0.001] * 20,
                                            collisionFramePositions=[[0.01 * k, 0, 0]
                                                                     for k in range(20)],
                                            physicsClientId=world.client)
        body = p.createMultiBody(0, probe, basePosition=[0, 0, 1], physicsClientId=world.client)
        assert len(p.getCollisionShapeData(body, -1, physicsClientId=world.client)) == MAX_COMPOUND
        T = _pose(pos + R @ [0.0, 0.0, 0.05], R[:, 1], np.array([0.0, 0.0, -1.0]))
        for name, spheres in (("pads-15", MAX_COMPOUND - 1), ("nominal", np.prod(PAD_GRID))):
            hand = Hand(world.client, g, T, cell=CONDITIONS[name])
            for side, links in zip((-1.0, 1.0), hand.finger_links):
                got = []
                for j in links:
                    s = p.getLinkState(hand.body, j, computeForwardKinematics=True,
                                       physicsClientId=world.client)
                    # a shape's frame is given in its link's inertial frame (s[0], s[1])
                    Rj = np.array(p.getMatrixFromQuaternion(s[1])).reshape(3, 3)
                    Rb = np.array(p.getMatrixFromQuaternion(p.getBasePositionAndOrientation(
                        hand.body, physicsClientId=world.client)[1])).reshape(3, 3)
                    base = np.array(p.getBasePositionAndOrientation(
                        hand.body, physicsClientId=world.client)[0])
                    for d in p.getCollisionShapeData(hand.body, j, physicsClientId=world.client):
                        if d[2] == p.GEOM_SPHERE:
                            # the sphere's centre, in the hand's frame (the fingers open)
                            world_c = Rj @ np.array(d[5]) + np.array(s[0])
                            got.append(Rb.T @ (world_c - base))
                assert len(got) == spheres
                want = np.array(_pad_spheres(g, side, half, fz))[:spheres]
                assert np.allclose(np.sort(np.array(got), axis=0), np.sort(want, axis=0),
                                   atol=1e-6)
            assert len(hand.joints) == 2 and hand.opening() == pytest.approx(g.max_opening)
            hand.close()
            hand.wait(0.5)
            assert hand.opening() < g.max_opening - 0.01
            q = [p.getJointState(hand.body, j, physicsClientId=world.client)[0]
                 for j in hand.joints]
            assert q[0] == pytest.approx(q[1], abs=1e-3)          # the linkage holds
            p.removeBody(hand.body, physicsClientId=world.client)
    finally:
        p.disconnect(world.client)


def test_measuring_the_footprint_leaves_the_object_as_it_lay():
    """The benchmark measures whether an object fits (world.footprint_width) after the camera
    looked and before the hand comes: the rays must not touch the world. A body given a
    collision group of its own for them lost its contacts with the table (Bullet rebuilds them
    on the next step), and a can at rest on its side rolled 2 cm during the approach. The width
    is the box's narrow side, whatever lies over it."""
    p, _ = pybullet()
    world, _, _ = _box_world()
    cid, box, table = world.client, world.obj, world.table
    try:
        before = p.getContactPoints(box, table, physicsClientId=cid)
        width = footprint_width(cid, box)
        after = p.getContactPoints(box, table, physicsClientId=cid)
        assert len(before) >= 3 and len(after) == len(before)
        np.testing.assert_allclose([c[5] for c in after], [c[5] for c in before])
        assert width == pytest.approx(0.035, abs=0.003)
        # a plate lying over the box does not hide it from the rays
        top = p.getAABB(box, physicsClientId=cid)[1][2]
        plate = p.createMultiBody(0, p.createCollisionShape(
            p.GEOM_BOX, halfExtents=[0.1, 0.1, 0.002], physicsClientId=cid),
            basePosition=[0.0, 0.0, top + 0.01], physicsClientId=cid)
        assert footprint_width(cid, box) == pytest.approx(width)
        p.removeBody(plate, physicsClientId=cid)
    finally:
        p.disconnect(cid)


def _slides_on_the_table(cell, slope: float) -> float:
    """How far (m) a box of the cell's friction slides in 2 s on the sim's table with gravity
    tilted to ``slope`` (tan of the incline)."""
    p, _ = pybullet()
    cid = connect()
    try:
        add_table(cid, cell.friction)
        shape = p.createCollisionShape(p.GEOM_BOX, halfExtents=[0.03, 0.03, 0.01],
                                       physicsClientId=cid)
        box = p.createMultiBody(0.2, shape, basePosition=[0.0, 0.0, 0.0101], physicsClientId=cid)
        p.changeDynamics(box, -1, lateralFriction=cell.friction, physicsClientId=cid)
        tilt = np.arctan(slope)
        p.setGravity(9.81 * np.sin(tilt), 0.0, -9.81 * np.cos(tilt), physicsClientId=cid)
        for _ in range(int(2.0 / TIME_STEP)):
            p.stepSimulation(physicsClientId=cid)
        return abs(p.getBasePositionAndOrientation(box, physicsClientId=cid)[0][0])
    finally:
        p.disconnect(cid)


@pytest.mark.parametrize("name", ["nominal", "friction-0.5", "mu-0.5"])
def test_a_cells_contact_friction_is_the_product_of_its_bodies(name):
    """Bullet multiplies two bodies' lateral friction: a cell's contact_friction (friction^2)
    is where a box of its friction starts to slide on its table."""
    from pairgrasp.sim.cell import CONDITIONS

    cell = CONDITIONS[name]
    assert cell.contact_friction == pytest.approx(cell.friction ** 2)
    assert _slides_on_the_table(cell, 0.85 * cell.contact_friction) < 1e-3
    assert _slides_on_the_table(cell, 1.15 * cell.contact_friction) > 0.05
    assert CONDITIONS["mu-0.5"].contact_friction == pytest.approx(0.5)


def test_an_eased_cell_starts_and_stops_the_hand_at_rest_and_the_sweep_at_full_speed():
    """A move of 0.1 m in 0.25 s (mean 0.4 m/s): by default the hand is at 70% of full speed
    within six steps (25 ms; the constraint's own lag); eased (cosine profile) it starts near
    rest, peaks at pi/2 x the mean mid-way and slows to near rest where it was asked to go."""
    from pairgrasp.sim.cell import conditions
    from pairgrasp.sim.hand import Hand

    p, _ = pybullet()
    world, pos, R = _box_world()
    cid = world.client
    try:
        T = _pose(pos + R @ [0.0, 0.0, 0.3], R[:, 1], np.array([0.0, 0.0, -1.0]))
        speeds = {}
        for name in ("nominal", "eased", "friction-0.5+eased"):
            hand = Hand(cid, PlanParams().gripper, T, cell=conditions(name)[0])   # at the pre-grasp
            hand.wait(0.2)
            up = hand.T.copy()
            up[2, 3] += 0.1
            seen = []
            hand.move_to(up, 0.25, on_step=lambda: seen.append(
                np.linalg.norm(p.getBaseVelocity(hand.body, physicsClientId=cid)[0])) and False)
            at = np.array(p.getBasePositionAndOrientation(hand.body, physicsClientId=cid)[0])
            assert np.linalg.norm(at - up[:3, 3]) < (0.01 if name == "nominal" else 0.004)
            speeds[name] = seen
            p.removeBody(hand.body, physicsClientId=cid)
        steps = speeds["nominal"]       # 60 steps of 1/240 s
        assert steps[5] > 0.7 * 0.4 and steps[-1] == pytest.approx(0.4, rel=0.05)
        for name in ("eased", "friction-0.5+eased"):
            smooth = speeds[name]
            assert smooth[0] < 0.02 and smooth[5] < 0.15 and smooth[-1] < 0.5 * steps[-1]
            assert max(smooth) == pytest.approx(0.4 * np.pi / 2, rel=0.05)
    finally:
        p.disconnect(cid)


def test_the_fingers_move_as_one_and_press_with_the_whole_pad():
    # the hand 8 mm off the box's centre along the closing axis: the first finger to touch
    # pushes the box until the other one touches, both having moved as far (a linkage)
    from pairgrasp.sim.hand import Hand

    p, _ = pybullet()
    world, pos, R = _box_world()
    try:
        center = pos + R @ [0.0, 0.0, 0.05] + 0.008 * R[:, 1]
        T = _pose(center, R[:, 1], np.array([0.0, 0.0, -1.0]))
        hand = Hand(world.client, PlanParams().gripper, T)
        hand.approach(1.0)
        hand.close()
        hand.wait(1.5)
        q = [p.getJointState(hand.body, j, physicsClientId=world.client)[0] for j in hand.joints]
        assert q[0] == pytest.approx(q[1], abs=5e-4)
        assert hand.opening() == pytest.approx(0.035, abs=0.002)
    finally:
        p.disconnect(world.client)
    # a hexagonal prism (a convex mesh) grasped across its flats at its centre holds through the
    # lift and the shakes (a box finger got one or two of Bullet's contact points: the prism
    # pivoted about the closing line and fell)
    world = build_world("hex-prism", np.random.default_rng(0))
    try:
        pos, orn = p.getBasePositionAndOrientation(world.obj, physicsClientId=world.client)
        R = np.array(p.getMatrixFromQuaternion(orn)).reshape(3, 3)
        T = _pose(np.array(pos) + R @ [0.0, 0.0, 0.03], R[:, 1], np.array([0.0, 0.0, -1.0]))
        outcome, detail = execute(world, PlanParams(), T)
        assert outcome == "success", detail
    finally:
        p.disconnect(world.client)


def test_a_trial_executes_the_grasp_pairgrasp_plan_returns_first():
    """The grasp executed is the scene list's first (what `pairgrasp plan` returns as grasps[0]),
    not the target object's own first: in this frame the view cuts the object into two and the
    two differ."""
    trial, extras = run_trial("random:60", 54, keep_images=True)
    sp = extras["plan"]
    assert len(sp.objects) == 2
    assert not np.allclose(sp.grasps.poses[0], sp.result.grasps.poses[0])
    assert np.allclose(trial.grasp["pose"], sp.grasps.poses[0])


def test_one_object_cut_in_two_at_a_crease_is_planned_whole_when_its_parts_have_no_grasp():
    """random:390 seen from this seed's camera, the hand as docs/example-hand.toml: splitting
    touching objects cuts it into two parts, and every grasp of each part meets the other part
    (the planner's answer was "no grasp", 3 of its 6 trials on seed 90000). Planned as one object
    it has grasps, with a warning saying why, and the first one holds."""
    from pathlib import Path

    from pairgrasp.config import load_params
    from pairgrasp.errors import NoGraspFound
    from pairgrasp.method.scene import UNCUT_WARNING, _plan_segmentation, plan_scene, segment
    from pairgrasp.perception.scene_input import scene_from_depth
    params = load_params(Path(__file__).parents[1] / "docs" / "example-hand.toml")
    trial, extras = run_trial("random:390", 90039, params=params, keep_images=True)
    scene = scene_from_depth(extras["depth"], KINECT_V1, extras["T_world_camera"])
    seg = segment(scene, params)
    assert len(seg.clusters) == 2 and seg.n_clusters == 1 and seg.uncut is not None
    with pytest.raises(NoGraspFound, match="collide with the scene"):
        _plan_segmentation(scene, seg, params=params, t0=0.0, all_objects=False, models=None,
                           reach=None)
    sp = plan_scene(scene, params)
    assert len(sp.objects) == 1 and len(sp.grasps) > 0 and UNCUT_WARNING in sp.warnings
    assert trial.outcome == "success" and np.allclose(trial.grasp["pose"], sp.grasps.poses[0])


def test_a_known_object_cut_in_two_is_recognised_whole(tmp_path):
    """The same view of random:390 with a catalogue holding its model (an object folder: its
    URDF as model.urdf, with the mesh's scale): each part alone shows too little of the model
    to be recognised, the cluster it was cut from is recognised, and the object is planned as
    one, on the model's template."""
    import shutil
    from pathlib import Path

    import pybullet_data

    from pairgrasp.config import load_params
    from pairgrasp.method.scene import plan_scene, recognize_object, segment
    from pairgrasp.perception.scene_input import scene_from_depth
    from pairgrasp.recognition import build_database
    src = Path(pybullet_data.getDataPath()) / "random_urdfs" / "390"
    folder = tmp_path / "catalogue" / "Random390"
    folder.mkdir(parents=True)
    shutil.copy(src / "390.obj", folder / "390.obj")
    shutil.copy(src / "390.urdf", folder / "model.urdf")
    models, _ = build_database(folder.parent)
    params = load_params(Path(__file__).parents[1] / "docs" / "example-hand.toml")
    _, extras = run_trial("random:390", 90039, params=params, execute_grasp=False,
                          keep_images=True)
    scene = scene_from_depth(extras["depth"], KINECT_V1, extras["T_world_camera"])
    seg = segment(scene, params)
    assert len(seg.clusters) == 2
    for idx in seg.clusters:
        assert recognize_object(seg.cloud[idx], models, params, scene.camera_position,
                                seg.support)[0] is None
    sp = plan_scene(scene, params, models=models)
    assert len(sp.objects) == 1 and sp.objects[0].recognition["matched"]
    assert sp.objects[0].recognition["model"] == "Random390" and len(sp.grasps) > 0
    assert "recognised-whole" in [row["stage"] for row in sp.stages]


def test_a_paired_rerun_executes_only_the_trials_whose_grasp_changed():
    """benchmark --against: the same planner changes nothing; another one re-executes exactly the
    trials whose grasp moved, each as a trial of its own would end, and counts won and lost."""
    from pairgrasp.config import PlanParams
    from pairgrasp.sim.benchmark import run_against, same_grasp

    base = run_benchmark(Study(["box", "random:3", "random:60"], 3, ["hold"], seed=4),
                         spread=QUIET)
    again = run_against(base, spread=QUIET)
    assert again["against"]["changed"] == 0
    assert [t["outcome"] for t in again["trials"]] == [t["outcome"] for t in base["trials"]]
    # fingertips never pushed deeper than mid-depth, no shallower top-down poses first
    other = PlanParams().replace(collision={"depth_offsets": (0.0,), "shallow_top_down": False})
    paired = run_against(base, params=other, spread=QUIET)
    moved = [k for k, (a, b) in enumerate(zip(base["trials"], paired["trials"]))
             if not same_grasp(a, b)]
    assert paired["against"]["changed"] == len(moved) >= 1
    for k, (a, b) in enumerate(zip(base["trials"], paired["trials"])):
        alone, _ = run_trial(a["object"], a["seed"], params=other)
        assert same_grasp(b, alone.to_dict())
        if k in moved:
            assert b["outcome"] == alone.outcome
        else:
            assert b["outcome"] == a["outcome"]
    row, = paired["against"]["rows"]
    assert row["before"] == base["summary"][0]["successes"]
    assert row["after"] == paired["summary"][0]["successes"]
    assert row["after"] - row["before"] == row["won"] - row["lost"] and row["changed"] == len(moved)


def test_a_report_from_before_the_whole_pads_is_re_run_with_its_own_pads():
    """A stored report whose cells name no full_pads ran with 15 pad spheres a finger: a paired
    re-run executes its changed trials with those (pads-15), and a new report's cells keep the
    whole grid."""
    from pairgrasp.sim.benchmark import stored_cells
    from pairgrasp.sim.cell import CONDITIONS, NOMINAL

    old = {k: v for k, v in NOMINAL.to_dict().items() if k != "full_pads"}
    cell, = stored_cells({"conditions": [old]})
    assert cell == dataclasses.replace(CONDITIONS["pads-15"], name="nominal")
    assert stored_cells({"conditions": [NOMINAL.to_dict()]}) == [NOMINAL] and NOMINAL.full_pads
    assert stored_cells({}) == [NOMINAL]


def test_the_two_camera_cell_plans_from_both_views_fused():
    """Cell cameras 2: a second camera at the same distance and elevation on the opposite side;
    the planner gets what either camera saw (more of the object than the first view alone, and
    both cameras' rays), and the trial records both cameras."""
    from pairgrasp.sim.cell import CONDITIONS
    from pairgrasp.sim.world import opposite_camera
    from pairgrasp.synthetic.scenes import camera_on_sphere

    target = np.array([0.01, -0.02, 0.04])
    T = camera_on_sphere(target, 0.6, np.radians(50), 0.3)
    assert np.allclose(opposite_camera(T, target),
                       camera_on_sphere(target, 0.6, np.radians(50), 0.3 + np.pi))
    one, ex1 = run_trial("box", 5, keep_images=True)
    two, ex2 = run_trial("box", 5, keep_images=True,
                         cell=CONDITIONS["two-cameras"])
    assert one.camera == two.camera and one.second_camera == []
    T1, T2 = np.array(two.camera), np.array(two.second_camera)
    assert T2[2, 3] == pytest.approx(T1[2, 3])
    # mirrored through the vertical line where the first camera's axis meets the target height
    at = T1[:3, 3] + (0.04 - T1[2, 3]) / T1[2, 2] * T1[:3, 2]
    assert np.allclose(T1[:2, 3] + T2[:2, 3], 2 * at[:2], atol=1e-9)
    assert ex2["plan"].frame == ex1["plan"].frame == "world"
    seen = ex2["plan"].result.obstacles.seen          # both cameras' rays for the landing test
    assert [v.camera.tolist() for v in seen.views] == [T1[:3, 3].tolist(), T2[:3, 3].tolist()]
    assert sum(o.size for o in ex2["plan"].objects) > 1.3 * sum(o.size for o in ex1["plan"].objects)
    assert two.outcome == "success"
