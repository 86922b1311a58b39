"""The preflight's checklist (pure) and what it expects of the cell, read from the graph files."""

from __future__ import annotations

import numpy as np
import pytest

from scoop_experiments.check_cell import branch_check, expectation_from_graph
from scoop_experiments.preflight import (
    CameraInfoSummary,
    CellExpectation,
    CellSnapshot,
    ImageSummary,
    TopicStats,
    checklist,
    evaluate,
    rate_from_arrivals,
)
from scoop_sim.sim import Q_PARK

EXPECT = CellExpectation(
    color_topic="/camera/camera/color/image_raw",
    depth_topic="/camera/camera/aligned_depth_to_color/image_raw",
    info_topic="/camera/camera/color/camera_info",
    joint_states_topic="/joint_states",
    current_pose_topic="/cartesian_compliance_controller/current_pose",
    target_topic="/cartesian_compliance_controller/target_frame",
    wrench_topic="/force_torque_sensor_broadcaster/wrench",
    zero_ft_service="/io_and_status_controller/zero_ftsensor",
    camera_frame="camera_color_optical_frame",
    base_frame="base_link",
    width=640,
    height=480,
    joint_names=("a", "b", "c", "d", "e", "f"),
    controller="cartesian_compliance_controller",
    controller_manager="/controller_manager",
    driver_node="/scoop_arm_driver",
)


def good_snapshot() -> CellSnapshot:
    topics = {}
    for req in EXPECT.topics():
        rate = 30.0 if req.type.startswith("sensor_msgs/msg/Ima") or "Info" in req.type else 100.0
        frames = {req.frame_id} if req.frame_id else ({"tool0_controller"} if "Wrench" in req.type else {""})
        topics[req.name] = TopicStats(
            types=[req.type],
            publishers=1,
            received=90,
            rate_hz=rate,
            frame_ids=frames,
            age_s=0.01,
            subscribers=1,
            subscriber_nodes=("cartesian_compliance_controller",) if "Wrench" in req.type else (),
        )
    topics[EXPECT.target_topic] = TopicStats(types=["geometry_msgs/msg/PoseStamped"], subscribers=1)
    return CellSnapshot(
        topics=topics,
        color=ImageSummary(640, 480, "rgb8"),
        depth=ImageSummary(640, 480, "16UC1"),
        camera_info=CameraInfoSummary(640, 480, "plumb_bob", (0.1, -0.05, 0.0, 0.0, 0.01)),
        forces_n=[0.3, 0.5, 0.4],
        controllers={
            "cartesian_compliance_controller": "active",
            "scaled_joint_trajectory_controller": "inactive",
            "force_torque_sensor_broadcaster": "active",
        },
        joints=dict(zip(EXPECT.joint_names, [0.0] * 6, strict=True)),
        driver_state="active",
    )


def on_branch(q: np.ndarray) -> str:
    return "" if q[2] <= 0.0 else "elbow up"


def failing(snap: CellSnapshot) -> dict[str, str]:
    return {c.name: c.detail for c in evaluate(EXPECT, snap, on_branch) if not c.passed}


def test_a_well_configured_cell_passes_every_check():
    checks = evaluate(EXPECT, good_snapshot(), on_branch)
    assert [c for c in checks if not c.passed] == []
    text = checklist(checks)
    assert text.splitlines()[-1] == f"preflight: {len(checks)} of {len(checks)} checks pass"
    assert all(line.startswith("[PASS] ") for line in text.splitlines()[:-1])
    names = {c.name for c in checks}
    for what in (
        "aligned depth",
        "camera_info",
        "F/T live",
        "F/T zeroed",
        "cartesian_compliance_controller active",
    ):
        assert what in names


def test_aligned_depth_off_fails_the_depth_lines_with_the_realsense_hint():
    snap = good_snapshot()
    snap.topics[EXPECT.depth_topic] = TopicStats()  # realsense-ros without align_depth.enable
    snap.depth = None
    bad = failing(snap)
    assert set(bad) == {f"aligned depth: {EXPECT.depth_topic}", "aligned depth"}
    assert "align_depth.enable" in bad[f"aligned depth: {EXPECT.depth_topic}"]


def test_an_inactive_controller_without_state_feedback_fails_with_how_to_switch_it():
    snap = good_snapshot()
    snap.controllers.update(
        {"cartesian_compliance_controller": "inactive", "scaled_joint_trajectory_controller": "active"}
    )
    snap.topics[EXPECT.current_pose_topic] = TopicStats()  # inactive: no current_pose
    bad = failing(snap)
    assert (
        "switch_controllers --activate cartesian_compliance_controller"
        in bad["cartesian_compliance_controller active"]
    )
    assert "scaled_joint_trajectory_controller" in bad["joints free for it"]
    assert "publish_state_feedback" in bad[f"controller state: {EXPECT.current_pose_topic}"]
    snap = good_snapshot()
    snap.topics[EXPECT.wrench_topic].subscriber_nodes = ("scoop_arm_driver",)  # ft_sensor_wrench not remapped
    assert (
        "-r /cartesian_compliance_controller/ft_sensor_wrench:="
        in failing(snap)["controller takes the wrench"]
    )
    snap.controllers = None
    snap.controller_error = "no such service within 3 s"
    assert failing(snap)["controller manager"].endswith("no such service within 3 s")


def test_a_wrench_that_is_not_zeroed_stale_or_in_another_frame_fails():
    snap = good_snapshot()
    snap.forces_n = [12.0, 11.5, 12.2]
    assert "--zero-ft" in failing(snap)["F/T zeroed"]
    snap = good_snapshot()
    snap.topics[EXPECT.wrench_topic].age_s = 3.0
    assert "3.00 s old" in failing(snap)["F/T live"]
    snap = good_snapshot()
    snap.topics[EXPECT.wrench_topic].frame_ids = {"base"}
    assert "tool0_controller" in failing(snap)["F/T live"]
    snap = good_snapshot()
    snap.zero_ft = "no such service within 3 s"
    assert set(failing(snap)) == {"F/T zeroing service"}


def test_topics_fail_on_type_rate_and_frame():
    snap = good_snapshot()
    snap.topics[EXPECT.color_topic].types = ["sensor_msgs/msg/CompressedImage"]
    snap.topics[EXPECT.joint_states_topic].rate_hz = 2.0
    snap.topics[EXPECT.info_topic].frame_ids = {"camera_link"}
    bad = failing(snap)
    assert "expected sensor_msgs/msg/Image" in bad[f"colour image: {EXPECT.color_topic}"]
    assert "2.0 Hz, expected >= 5 Hz" in bad[f"joint states: {EXPECT.joint_states_topic}"]
    assert "expected 'camera_color_optical_frame'" in bad[f"camera_info: {EXPECT.info_topic}"]


def test_qos_mismatch_and_camera_model_problems_are_named():
    snap = good_snapshot()
    snap.topics[EXPECT.color_topic].qos_problems = ["camera -> scoop_capture: reliability mismatch"]
    snap.camera_info = CameraInfoSummary(1280, 720, "plumb_bob", (0.0,) * 5)
    snap.depth = ImageSummary(848, 480, "16UC1")
    bad = failing(snap)
    assert "reliability mismatch" in bad["QoS: publishers vs our subscribers"]
    assert "the graph expects 640x480" in bad["camera_info"]
    assert "not aligned to colour" in bad["aligned depth"]
    snap = good_snapshot()
    snap.camera_info = CameraInfoSummary(640, 480, "fisheye_x", (0.2, 0.0, 0.0, 0.0))
    assert "capture undoes only plumb_bob" in failing(snap)["camera_info"]


def test_the_arm_must_be_on_the_branch_with_every_joint_and_the_driver_active():
    snap = good_snapshot()
    snap.joints["c"] = 1.0
    snap.driver_state = "inactive"
    bad = failing(snap)
    assert bad["arm on the planner's IK branch"].endswith("elbow up")
    assert "activate it" in bad["arm driver /scoop_arm_driver active"]
    del snap.joints["f"]
    assert "joints missing from /joint_states: f" in failing(snap)["arm on the planner's IK branch"]


def test_rates_come_from_arrival_times():
    assert rate_from_arrivals([0.0, 0.5, 1.0, 1.5]) == pytest.approx(2.0)
    assert rate_from_arrivals([1.0]) is None


@pytest.mark.parametrize("graph", ["real_cell", "sim_mission"])
def test_the_expectation_is_what_the_graph_file_configures(graph):
    e = expectation_from_graph(graph)
    assert e.wrench_topic == "/force_torque_sensor_broadcaster/wrench"
    assert e.zero_ft_service == "/io_and_status_controller/zero_ftsensor"
    assert e.current_pose_topic == "/cartesian_compliance_controller/current_pose"
    assert e.controller == "cartesian_compliance_controller"
    assert e.depth_topic == "/camera/camera/aligned_depth_to_color/image_raw"
    assert e.camera_frame == "camera_color_optical_frame"
    assert e.driver_node == "/scoop_arm_driver"
    assert (e.width, e.height) == (640, 480)
    assert len(e.joint_names) == 6


def test_the_branch_check_takes_the_parked_arm_and_refuses_the_other_elbow():
    check = branch_check()
    assert check(np.asarray(Q_PARK, dtype=float)) == ""
    q = np.asarray(Q_PARK, dtype=float).copy()
    q[2] = -q[2]
    assert "IK branch" in check(q)
    q = np.asarray(Q_PARK, dtype=float).copy()
    q[0] = 7.0
    assert "joint limits" in check(q)


def test_scoop_check_cell_refuses_a_bad_domain_or_duration_with_exit_2(monkeypatch, capsys):
    from scoop_experiments.check_cell import main

    for argv in (["--domain-id", "500"], ["--domain-id", "x"], ["--duration", "nan"], ["--duration", "0.1"]):
        with pytest.raises(SystemExit) as exit_:
            main(argv)
        assert exit_.value.code == 2, argv
    monkeypatch.setenv("ROS_DOMAIN_ID", "999")
    with pytest.raises(SystemExit) as exit_:
        main([])
    assert exit_.value.code == 2 and "$ROS_DOMAIN_ID" in capsys.readouterr().err
