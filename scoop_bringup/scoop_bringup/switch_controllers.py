"""``scoop_switch_controllers``'s pure part: its arguments, the request, the exit codes.

The one-shot that switches controllers in a ros2_control controller manager, as
``ros2 control switch_controllers`` (and the spawner) do on a full ROS 2 install: one
``<controller_manager>/switch_controller`` call (controller_manager_msgs/srv/SwitchController),
then the controllers' states from ``<controller_manager>/list_controllers``, printed. The sim
graph runs it once at start to do what an operator does on the real cell: switch FZI's
``cartesian_compliance_controller`` on and the UR driver's
``scaled_joint_trajectory_controller``, which holds the same joints, off (:data:`COMPLIANCE_ON`).

    scoop_switch_controllers --activate cartesian_compliance_controller \\
        --deactivate scaled_joint_trajectory_controller [--strict | --best-effort] \\
        [--activate-asap] [--switch-timeout 5] [--controller-manager /controller_manager] \\
        [--controller-manager-timeout 60]

Exit codes: :data:`EXIT_OK` switched (or nothing needed switching, best effort), :data:`EXIT_REFUSED`
the manager answered ``ok: false`` (its message is printed), :data:`EXIT_USAGE` bad arguments,
:data:`EXIT_NO_MANAGER` the service did not appear in time, :data:`EXIT_NO_ANSWER` the call went
unanswered. No rclpy here (``switch_controllers_cli`` is the ROS part).
"""

from __future__ import annotations

import argparse
import math
import re
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

from controller_manager_msgs.srv import SwitchController
from scoop_bringup.errors import BringupError

EXIT_OK = 0
EXIT_REFUSED = 1
EXIT_USAGE = 2  # argparse's own code for bad arguments
EXIT_NO_MANAGER = 3
EXIT_NO_ANSWER = 4

COMPLIANCE_CONTROLLER = "cartesian_compliance_controller"
JOINT_TRAJECTORY_CONTROLLER = "scaled_joint_trajectory_controller"
DEFAULT_CONTROLLER_MANAGER = "/controller_manager"
# What the real cell's operator switches before a mission, and the sim graph does at start.
COMPLIANCE_ON = ["--activate", COMPLIANCE_CONTROLLER, "--deactivate", JOINT_TRAJECTORY_CONTROLLER, "--strict"]

_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")  # a controller is a ROS node: node-name rules
_MANAGER = re.compile(r"^/?[A-Za-z_][A-Za-z0-9_]*(/[A-Za-z_][A-Za-z0-9_]*)*$")


class SwitchArgumentError(BringupError):
    """Arguments of scoop_switch_controllers that cannot make a request."""


@dataclass(frozen=True)
class SwitchPlan:
    """One switch: the request's fields and where and how long to wait for the manager.

    ``switch_timeout_s``: the request's timeout (s; 0 = the manager's default, 1 s);
    ``manager_timeout_s``: how long to wait for the service to appear (s)."""

    activate: tuple[str, ...]
    deactivate: tuple[str, ...]
    strictness: int
    activate_asap: bool
    switch_timeout_s: float
    controller_manager: str
    manager_timeout_s: float

    @property
    def switch_service(self) -> str:
        return f"{self.controller_manager.rstrip('/')}/switch_controller"

    @property
    def list_service(self) -> str:
        return f"{self.controller_manager.rstrip('/')}/list_controllers"

    def request(self) -> SwitchController.Request:
        """The SwitchController request (timeout split into sec and nanosec)."""
        sec = math.floor(self.switch_timeout_s)
        req = SwitchController.Request(
            activate_controllers=list(self.activate),
            deactivate_controllers=list(self.deactivate),
            strictness=self.strictness,
            activate_asap=self.activate_asap,
        )
        req.timeout.sec = sec
        req.timeout.nanosec = min(999_999_999, round((self.switch_timeout_s - sec) * 1e9))
        return req

    def describe(self) -> str:
        strictness = {
            SwitchController.Request.STRICT: "strict",
            SwitchController.Request.BEST_EFFORT: "best effort",
        }
        parts = []
        if self.activate:
            parts.append(f"activate [{', '.join(self.activate)}]")
        if self.deactivate:
            parts.append(f"deactivate [{', '.join(self.deactivate)}]")
        how = strictness.get(self.strictness, "the manager's default strictness")
        return f"{' and '.join(parts)} in {self.controller_manager} ({how})"


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="scoop_switch_controllers",
        description="Switch controllers in a ros2_control controller manager (one switch_controller call), "
        "as `ros2 control switch_controllers` does; then print every controller's state.",
    )
    ap.add_argument("--activate", nargs="+", default=[], metavar="NAME", help="controllers to activate")
    ap.add_argument("--deactivate", nargs="+", default=[], metavar="NAME", help="controllers to deactivate")
    how = ap.add_mutually_exclusive_group()
    how.add_argument(
        "--strict", action="store_true", help="any problem fails the whole switch (nothing switches)"
    )
    how.add_argument(
        "--best-effort",
        action="store_true",
        help="skip unknown names and controllers already in the wanted state",
    )
    ap.add_argument("--activate-asap", action="store_true", help="activate as soon as the hardware is ready")
    ap.add_argument(
        "--switch-timeout",
        type=float,
        default=5.0,
        metavar="S",
        help="s the manager may take (0: its default, 1 s)",
    )
    ap.add_argument(
        "-c",
        "--controller-manager",
        default=DEFAULT_CONTROLLER_MANAGER,
        metavar="NAME",
        help="the controller manager's node name (default /controller_manager, the UR driver's)",
    )
    ap.add_argument(
        "--controller-manager-timeout",
        type=float,
        default=60.0,
        metavar="S",
        help="s to wait for its switch_controller service to appear",
    )
    return ap


def plan_from(args: argparse.Namespace) -> SwitchPlan:
    """Check parsed arguments and make the plan; SwitchArgumentError names what is wrong."""
    for name in [*args.activate, *args.deactivate]:
        if not _NAME.match(name):
            raise SwitchArgumentError(
                f"{name!r} is not a controller name (letters, digits and _, not first a digit)"
            )
    if not args.activate and not args.deactivate:
        raise SwitchArgumentError("nothing to switch: give --activate and/or --deactivate")
    if not _MANAGER.match(args.controller_manager):
        raise SwitchArgumentError(f"--controller-manager {args.controller_manager!r} is not a ROS node name")
    for flag, value in (
        ("--switch-timeout", args.switch_timeout),
        ("--controller-manager-timeout", args.controller_manager_timeout),
    ):
        if not math.isfinite(value) or value < 0.0 or value > 3600.0:
            raise SwitchArgumentError(f"{flag} {value} must be between 0 and 3600 s")
    strictness = 0  # the manager's default (best effort), as ros2 control switch_controllers sends
    if args.strict:
        strictness = SwitchController.Request.STRICT
    elif args.best_effort:
        strictness = SwitchController.Request.BEST_EFFORT
    manager = (
        args.controller_manager if args.controller_manager.startswith("/") else "/" + args.controller_manager
    )
    return SwitchPlan(
        activate=tuple(args.activate),
        deactivate=tuple(args.deactivate),
        strictness=strictness,
        activate_asap=bool(args.activate_asap),
        switch_timeout_s=float(args.switch_timeout),
        controller_manager=manager,
        manager_timeout_s=float(args.controller_manager_timeout),
    )


def parse_plan(argv: Sequence[str]) -> SwitchPlan:
    """The plan of a command line (without ROS arguments); SystemExit(EXIT_USAGE) with argparse's
    message on bad arguments."""
    ap = _parser()
    args = ap.parse_args(list(argv))
    try:
        return plan_from(args)
    except SwitchArgumentError as e:
        ap.error(str(e))  # exits EXIT_USAGE
        raise  # unreachable: ap.error exits


def outcome(ok: bool, message: str) -> tuple[int, str]:
    """The exit code and the line to print for the manager's answer."""
    text = message.strip() or ("switched" if ok else "the controller manager refused the switch")
    if ok:
        return EXIT_OK, text
    return EXIT_REFUSED, f"switch refused: {text}"


def format_controllers(rows: Iterable[tuple[str, str, str]]) -> str:
    """``(name, type, state)`` rows as aligned lines, as ``ros2 control list_controllers`` prints."""
    rows = list(rows)
    if not rows:
        return "(no controllers loaded)"
    width = max(len(name) for name, _t, _s in rows)
    twidth = max(len(t) for _n, t, _s in rows)
    return "\n".join(f"{name:<{width}}  {t:<{twidth}}  {state}" for name, t, state in rows)
