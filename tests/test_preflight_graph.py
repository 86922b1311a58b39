"""The preflight against conformance doubles of the real stack: the simulator started as the vendor
stacks start (realsense-ros without aligned depth, FZI's controller without state feedback and
loaded inactive beside the UR driver's joint trajectory controller, the arm driver unconfigured).

``scoop_check_cell``'s checks fail with the lines an operator must act on; once configured (the
camera's ``align_depth.enable``, the controller's ``solver.publish_state_feedback``, the switch of
controllers, the driver's activation) every check passes, and a mission succeeds through them.
"""

from __future__ import annotations

import os
import subprocess
import sys
import time

import pytest
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters

from scoop_bringup.testing import (
    activate,
    activate_compliance_controller,
    call,
    sim_mission_nodes,
    wait_for_service,
)
from scoop_experiments.check_cell import expectation_from_graph, preflight

pytestmark = [pytest.mark.graph, pytest.mark.slow]


def set_bool(node, target: str, name: str, value: bool) -> None:
    client = wait_for_service(node, SetParameters, f"{target}/set_parameters", timeout=60)
    param = Parameter(name=name, value=ParameterValue(type=ParameterType.PARAMETER_BOOL, bool_value=value))
    res = call(client, SetParameters.Request(parameters=[param]))
    assert res.results[0].successful, res.results[0].reason
    node.destroy_client(client)


def run_preflight(node):
    checks, _ = preflight(expectation_from_graph("sim_mission"), 3.0, True, context=node.context)
    return {c.name: c for c in checks}


def test_the_preflight_fails_on_a_misconfigured_cell_and_passes_once_configured(
    graph, ros_node, ros_domain_id, tmp_path
):
    nodes, base_dir = sim_mission_nodes(tmp_path / "records")
    # the vendor stacks as they start by themselves: no one-shot switch, no lifecycle manager
    nodes = [n for n in nodes if n["executable"] not in ("scoop_switch_controllers", "lifecycle_node")]
    for n in nodes:
        if n["executable"] == "sim_node":
            n["parameters"] = [
                *n.get("parameters", []),
                {"align_depth.enable": False},
                {"solver.publish_state_feedback": False},
            ]
    graph.start(nodes, base_dir=base_dir)
    wait_for_service(ros_node, SetParameters, "/scoop_sim/set_parameters", timeout=120)
    wait_for_service(ros_node, SetParameters, "/scoop_arm_driver/set_parameters", timeout=120)
    time.sleep(2.0)  # discovery of every endpoint

    first = run_preflight(ros_node)
    failed = {name for name, c in first.items() if not c.passed}
    e = expectation_from_graph("sim_mission")
    assert failed == {
        f"aligned depth: {e.depth_topic}",
        "aligned depth",
        f"controller state: {e.current_pose_topic}",
        "cartesian_compliance_controller active",
        "joints free for it",
        "arm driver /scoop_arm_driver active",
    }, {n: first[n].detail for n in failed}
    assert "align_depth.enable" in first[f"aligned depth: {e.depth_topic}"].detail
    assert "switch_controllers" in first["cartesian_compliance_controller active"].detail
    assert "scaled_joint_trajectory_controller" in first["joints free for it"].detail
    assert first["controller takes the wrench"].passed  # the simulator remaps ft_sensor_wrench as told
    # the mission refuses to start on the failed preflight: checklist, one sentence, exit 1, no goal
    refused = subprocess.run(
        [
            sys.executable, "-m", "scoop_experiments.mission_cli", "--no-graph", "--domain-id", str(ros_domain_id),
            "--keep-terrain", "--policy", "vol-max", "--budget", "1", "--out", str(tmp_path / "refused"),
        ],
        env=dict(os.environ), capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    assert refused.returncode == 1, refused.stdout[-3000:] + refused.stderr[-3000:]
    assert "the preflight failed: not starting (--skip-preflight" in refused.stdout
    assert "[FAIL] aligned depth" in refused.stdout
    assert not list((tmp_path / "records").rglob("*.mcap")), "a mission started despite the preflight"

    set_bool(ros_node, "/scoop_sim", "align_depth.enable", True)
    set_bool(ros_node, "/cartesian_compliance_controller", "solver.publish_state_feedback", True)
    activate_compliance_controller(ros_node)
    activate(ros_node, "/scoop_arm_driver")
    second = run_preflight(ros_node)
    assert all(c.passed for c in second.values()), {n: c.detail for n, c in second.items() if not c.passed}

    # a mission through them: scoop_mission runs the same preflight before its goal
    out = tmp_path / "mission"
    proc = subprocess.run(
        [
            sys.executable, "-m", "scoop_experiments.mission_cli", "--no-graph", "--domain-id", str(ros_domain_id),
            "--policy", "vol-max", "--threshold", "2e-6", "--budget", "3", "--out", str(out),
        ],
        env=dict(os.environ), capture_output=True, text=True, timeout=900,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    assert "preflight: all" in proc.stdout
    assert "SUCCESS" in proc.stdout
