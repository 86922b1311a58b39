"""The controller bookkeeping of ros2_control's controller manager, as the simulator serves it.

On the real cell the UR driver's ``/controller_manager`` holds the arm's controllers: the
broadcasters (joint states, F/T sensor, TCP pose, speed scaling) and the GPIO controller
(``zero_ftsensor``) active, ``scaled_joint_trajectory_controller`` active and holding the
joints, and FZI's ``cartesian_compliance_controller`` loaded **inactive**: it claims the same
joint position command interfaces as the trajectory controller, so switching it on means
switching that one off in the same ``switch_controller`` call. This module is that state and
the rules of a switch (ros2_control Jazzy's ``ControllerManager::switch_controller``), without
ROS: the simulator's node converts the service messages and acts on what switched.

The rules, in upstream's order:

1. ``strictness`` 0 is the manager's default, best effort; ``AUTO`` and ``FORCE_AUTO`` are
   treated as ``BEST_EFFORT`` (as Jazzy's manager does); any other value is refused here.
2. Names no controller has: ``STRICT`` fails the whole request; ``BEST_EFFORT`` skips them and
   fails only when every name of a non-empty list (activate or deactivate) is unknown.
3. A controller to activate that is already active (and not also deactivated), or one to
   deactivate that is not active: ``STRICT`` fails, ``BEST_EFFORT`` drops it from the request.
4. Nothing left to switch: success, "no controllers need to be activated or deactivated".
5. Command interfaces: a controller to activate may not claim an interface that an active
   controller, not deactivated in the same request, holds, nor one that another controller
   being activated claims: the request fails whatever the strictness.
6. Deactivations happen before activations, all in one step.

``activate_asap`` and ``timeout`` are accepted (a switch here completes at once, so neither can
make it fail); a negative or non-finite timeout is refused with a sentence.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from enum import IntEnum

from scoop_description import UR5E

COMPLIANCE_CONTROLLER = "cartesian_compliance_controller"
JOINT_TRAJECTORY_CONTROLLER = "scaled_joint_trajectory_controller"
JOINT_STATE_BROADCASTER = "joint_state_broadcaster"
FT_BROADCASTER = "force_torque_sensor_broadcaster"
IO_AND_STATUS_CONTROLLER = "io_and_status_controller"

ACTIVE = "active"
INACTIVE = "inactive"


class Strictness(IntEnum):
    """SwitchController's strictness values (controller_manager_msgs/srv/SwitchController)."""

    DEFAULT = 0  # the manager's default: best effort
    BEST_EFFORT = 1
    STRICT = 2
    AUTO = 3
    FORCE_AUTO = 4


@dataclass(frozen=True)
class ControllerSpec:
    """One loaded controller: its name, plugin type, the interfaces it claims and reads."""

    name: str
    type: str
    command_interfaces: tuple[str, ...] = ()  # claimed while active, e.g. "elbow_joint/position"
    state_interfaces: tuple[str, ...] = ()
    update_rate: int = 500  # Hz, the UR driver's controller_manager rate


@dataclass(frozen=True)
class ControllerView:
    """A controller as list_controllers reports it."""

    name: str
    type: str
    state: str  # "active" or "inactive"
    update_rate: int
    claimed_interfaces: tuple[str, ...]  # empty unless active
    required_command_interfaces: tuple[str, ...]
    required_state_interfaces: tuple[str, ...]


@dataclass(frozen=True)
class SwitchResult:
    """The answer to one switch request: ``ok`` and ``message`` as the service returns them."""

    ok: bool
    message: str
    activated: tuple[str, ...] = ()  # in request order
    deactivated: tuple[str, ...] = ()


def _joint_interfaces(kind: str) -> tuple[str, ...]:
    return tuple(f"{j}/{kind}" for j in UR5E.joint_names)


def _joint_states() -> tuple[str, ...]:
    return tuple(f"{j}/{k}" for j in UR5E.joint_names for k in ("position", "velocity"))


_FT = tuple(f"tcp_fts_sensor/{q}.{a}" for q in ("force", "torque") for a in "xyz")
_TCP = tuple(f"tcp_pose/position.{a}" for a in "xyz") + tuple(f"tcp_pose/orientation.{a}" for a in "xyzw")

# The UR driver's controllers on a UR5e (ur_robot_driver's ur_controllers.yaml, Jazzy) plus
# FZI's cartesian_compliance_controller (scoop_bringup/config/vendor/ur_compliance_controller.yaml),
# with their start states as the driver's launch file and the controller's spawner (--inactive)
# leave them.
UR_CONTROLLERS: tuple[tuple[ControllerSpec, bool], ...] = (
    (
        ControllerSpec(
            JOINT_STATE_BROADCASTER,
            "joint_state_broadcaster/JointStateBroadcaster",
            state_interfaces=_joint_states(),
        ),
        True,
    ),
    (
        ControllerSpec(
            IO_AND_STATUS_CONTROLLER,
            "ur_controllers/GPIOController",
            command_interfaces=(
                "zero_ftsensor/zero_ftsensor_cmd",
                "zero_ftsensor/zero_ftsensor_async_success",
            ),
        ),
        True,
    ),
    (
        ControllerSpec(
            "speed_scaling_state_broadcaster",
            "ur_controllers/SpeedScalingStateBroadcaster",
            state_interfaces=("speed_scaling/speed_scaling_factor",),
        ),
        True,
    ),
    (
        ControllerSpec(
            FT_BROADCASTER,
            "force_torque_sensor_broadcaster/ForceTorqueSensorBroadcaster",
            state_interfaces=_FT,
        ),
        True,
    ),
    (ControllerSpec("tcp_pose_broadcaster", "pose_broadcaster/PoseBroadcaster", state_interfaces=_TCP), True),
    (
        ControllerSpec(
            JOINT_TRAJECTORY_CONTROLLER,
            "ur_controllers/ScaledJointTrajectoryController",
            command_interfaces=_joint_interfaces("position"),
            state_interfaces=(*_joint_states(), "speed_scaling/speed_scaling_factor"),
        ),
        True,
    ),
    (
        ControllerSpec(
            "joint_trajectory_controller",
            "joint_trajectory_controller/JointTrajectoryController",
            command_interfaces=_joint_interfaces("position"),
            state_interfaces=_joint_states(),
        ),
        False,
    ),
    (
        ControllerSpec(
            "forward_velocity_controller",
            "velocity_controllers/JointGroupVelocityController",
            command_interfaces=_joint_interfaces("velocity"),
        ),
        False,
    ),
    (
        ControllerSpec(
            COMPLIANCE_CONTROLLER,
            "cartesian_compliance_controller/CartesianComplianceController",
            command_interfaces=_joint_interfaces("position"),
            state_interfaces=_joint_interfaces("position"),
        ),
        False,
    ),
)


@dataclass
class ControllerManager:
    """The loaded controllers and which are active; :meth:`switch` applies a switch request."""

    specs: dict[str, ControllerSpec] = field(default_factory=dict)
    active: set[str] = field(default_factory=set)

    @classmethod
    def ur_cell(cls) -> ControllerManager:
        """The real cell's controllers in their start states (compliance controller inactive)."""
        return cls.with_controllers(UR_CONTROLLERS)

    @classmethod
    def with_controllers(cls, controllers: Iterable[tuple[ControllerSpec, bool]]) -> ControllerManager:
        """A manager holding ``(spec, active at start)`` pairs, in list order."""
        manager = cls()
        for spec, active in controllers:
            if spec.name in manager.specs:
                raise ValueError(f"two controllers are named {spec.name!r}")
            manager.specs[spec.name] = spec
            if active:
                manager.active.add(spec.name)
        manager._check_claims(manager.active)
        return manager

    def _check_claims(self, active: set[str]) -> None:
        owner: dict[str, str] = {}
        for name in self.specs:
            if name not in active:
                continue
            for itf in self.specs[name].command_interfaces:
                if itf in owner:
                    raise ValueError(f"{name!r} and {owner[itf]!r} would both claim {itf!r}")
                owner[itf] = name

    def is_active(self, name: str) -> bool:
        return name in self.active

    def state(self, name: str) -> str:
        """ "active" or "inactive"; KeyError for a name no controller has."""
        if name not in self.specs:
            raise KeyError(name)
        return ACTIVE if name in self.active else INACTIVE

    def controllers(self) -> list[ControllerView]:
        """Every controller in load order, as list_controllers reports them."""
        return [
            ControllerView(
                name=s.name,
                type=s.type,
                state=self.state(s.name),
                update_rate=s.update_rate,
                claimed_interfaces=s.command_interfaces if s.name in self.active else (),
                required_command_interfaces=s.command_interfaces,
                required_state_interfaces=s.state_interfaces,
            )
            for s in self.specs.values()
        ]

    def switch(
        self,
        activate: Sequence[str],
        deactivate: Sequence[str],
        strictness: int = Strictness.DEFAULT,
        activate_asap: bool = False,
        timeout_s: float = 0.0,
    ) -> SwitchResult:
        """Apply one SwitchController request (the module docstring's rules); the state
        changes only when the result is ok and names controllers that switched."""
        del activate_asap  # a switch here completes at once: nothing to wait for
        if strictness not in tuple(Strictness):
            return SwitchResult(
                False,
                f"strictness {strictness} is not one of BEST_EFFORT (1), STRICT (2), AUTO (3), "
                "FORCE_AUTO (4) or 0 (the default, best effort)",
            )
        if not math.isfinite(timeout_s) or timeout_s < 0.0:
            return SwitchResult(False, f"timeout {timeout_s} s must be finite and >= 0 (0: the default 1 s)")
        strict = strictness == Strictness.STRICT

        to_deactivate: list[str] = []
        to_activate: list[str] = []
        for names, request, action in (
            (deactivate, to_deactivate, "deactivate"),
            (activate, to_activate, "activate"),
        ):
            unknown = []
            for name in names:
                if name in self.specs:
                    if name not in request:
                        request.append(name)
                    continue
                why = f"Could not {action} controller with name '{name}' because no controller with this name exists"
                if strict:
                    return SwitchResult(False, why)
                unknown.append(why)
            if names and not request:  # every name of this list is unknown
                return SwitchResult(False, "\n".join(unknown))

        for name in list(to_activate):
            if name in self.active and name not in to_deactivate:
                why = f"Controller with name '{name}' is already active."
                if strict:
                    return SwitchResult(False, why)
                to_activate.remove(name)
        for name in list(to_deactivate):
            if name not in self.active:
                why = f"Controller with name '{name}' can not be deactivated since it is not active."
                if strict:
                    return SwitchResult(False, why)
                to_deactivate.remove(name)
        if not to_activate and not to_deactivate:
            return SwitchResult(
                True, "After checking the controllers, no controllers need to be activated or deactivated."
            )

        freed = {itf for name in to_deactivate for itf in self.specs[name].command_interfaces}
        held = {itf: name for name in self.active for itf in self.specs[name].command_interfaces}
        taking: dict[str, str] = {}
        for name in to_activate:
            if name in to_deactivate:  # restarted in the same step: keeps its own interfaces
                continue
            for itf in self.specs[name].command_interfaces:
                if itf in held and itf not in freed:
                    return SwitchResult(
                        False,
                        f"Unable to activate controller '{name}' since the command interface '{itf}' is "
                        f"currently claimed by another controller ('{held[itf]}').",
                    )
                if itf in taking:
                    return SwitchResult(
                        False,
                        f"Unable to activate controller '{name}' since the command interface '{itf}' will "
                        f"be used by another controller that is being activated ('{taking[itf]}').",
                    )
                taking[itf] = name

        self.active -= set(to_deactivate)
        self.active |= set(to_activate)
        lines = ["Successfully switched controllers!"]
        if not strict:
            if to_deactivate:
                lines.append(f"Deactivated controllers: [ {' '.join(to_deactivate)} ]")
            if to_activate:
                lines.append(f"Activated controllers: [ {' '.join(to_activate)} ]")
        return SwitchResult(True, "\n".join(lines), tuple(to_activate), tuple(to_deactivate))
