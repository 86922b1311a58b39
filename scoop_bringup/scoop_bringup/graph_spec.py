"""Graph files: which nodes to start, with which parameters and remappings.

A graph file is YAML::

    nodes:
      - package: scoop_sim          # required: ament package of the executable
        executable: sim_node        # required: as `ros2 run scoop_sim sim_node`
        name: scoop_sim             # optional: node name (remaps __node)
        namespace: /                # optional
        parameters:                 # optional: files and inline mappings, applied in order
          - package://scoop_description/config/cell.yaml   # a package's share directory
          - sim.yaml                                   # relative to this graph file
          - {publish_rate: 30.0}                       # inline
        remappings: {/in: /out}     # optional
        arguments: []               # optional: extra command-line arguments
        required: false             # optional: the whole graph stops when this node exits
                                    # (for good: after its respawns, if any)
        respawn: false              # optional: start the node again when it exits
        respawn_delay: 1.0          # optional: s to wait before each restart
        max_restarts: 5             # optional: restarts before it stays down (0..1000)
        one_shot: false             # optional: a step that runs once and exits (as a launch
                                    # file's spawner): neither required nor respawned; clients
                                    # that start the graph wait for it to exit 0
        env: {KEY: value}           # optional: extra environment variables

Everything is checked when the file is read, before any node starts, with the file's name
in the message: keys, types (``required``/``respawn`` are YAML booleans, not strings), node
names and namespaces (ROS name rules), parameter names and values (types a ROS parameter can
hold: bool, int, float, string, or a list of one of them), parameter files (readable YAML).

Both the `scoop_launch` supervisor and `launch/scoop.launch.py` read this format, so a
graph behaves the same here and on a machine with a full ROS 2 install. Pure module:
no rclpy.
"""

from __future__ import annotations

import math
import os
import pathlib
import re
import shlex
import tempfile
from dataclasses import dataclass, field
from typing import Any

import yaml

from scoop_bringup.errors import BringupError

_NODE_KEYS = {
    "package",
    "executable",
    "name",
    "namespace",
    "parameters",
    "remappings",
    "arguments",
    "required",
    "respawn",
    "respawn_delay",
    "max_restarts",
    "one_shot",
    "env",
}
_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")  # a ROS node name / namespace token
_PARAM_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*([./][A-Za-z_][A-Za-z0-9_]*)*$")
MAX_RESTARTS_LIMIT = 1000


@dataclass
class NodeSpec:
    """One node of a graph."""

    package: str
    executable: str
    name: str = ""
    namespace: str = ""
    parameter_files: list[str] = field(default_factory=list)
    parameters: dict[str, Any] = field(default_factory=dict)
    remappings: dict[str, str] = field(default_factory=dict)
    arguments: list[str] = field(default_factory=list)
    required: bool = False
    respawn: bool = False
    respawn_delay: float = 1.0  # s
    max_restarts: int = 5
    one_shot: bool = False  # runs once and exits (0 = done); never required or respawned
    env: dict[str, str] = field(default_factory=dict)

    @property
    def label(self) -> str:
        """A short name for logs: the node name, else the executable."""
        return self.name or self.executable


def resolve_path(ref: str, base_dir: pathlib.Path) -> pathlib.Path:
    """Resolve ``package://pkg/rel/path`` or a path relative to ``base_dir``."""
    if ref.startswith("package://"):
        from ament_index_python.packages import PackageNotFoundError, get_package_share_directory

        pkg, _, rel = ref[len("package://") :].partition("/")
        try:
            path = pathlib.Path(get_package_share_directory(pkg)) / rel
        except PackageNotFoundError as exc:
            raise BringupError(
                f"package '{pkg}' of '{ref}' is not installed (is the workspace sourced?)"
            ) from exc
    else:
        path = pathlib.Path(os.path.expandvars(os.path.expanduser(ref)))
        if not path.is_absolute():
            path = base_dir / path
    if not path.is_file():
        raise BringupError(f"parameter file '{ref}' not found (looked at {path})")
    try:
        doc = yaml.safe_load(path.read_text())
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as exc:
        raise BringupError(f"parameter file '{path}' is not readable YAML: {_one_line(exc)}") from exc
    if not isinstance(doc, dict):
        raise BringupError(f"parameter file '{path}' must be a mapping of node names to ros__parameters")
    return path


def _one_line(exc: BaseException) -> str:
    return " ".join(str(exc).split()) or type(exc).__name__


def _parameter_error(name: Any, value: Any) -> str:
    """Why ``name: value`` cannot be a ROS parameter, or "" when it can."""
    if not isinstance(name, str) or not _PARAM_NAME.match(name):
        return f"parameter name {name!r} is not a ROS parameter name (letters, digits, '_', '.' between)"
    scalar = (bool, int, float, str)
    if isinstance(value, float) and not math.isfinite(value):
        return ""  # .nan and .inf are valid YAML floats, and ROS parameters may hold them
    if isinstance(value, scalar):
        return ""
    if isinstance(value, list) and value:
        kinds = {bool if isinstance(v, bool) else type(v) for v in value}
        if kinds <= set(scalar) and (len(kinds) == 1 or kinds == {int, float}):
            return ""
        return f"parameter {name}: a list must hold values of one type (bool, int, float or string)"
    what = "an empty list (its type is unknown)" if value == [] else type(value).__name__
    return f"parameter {name}: {what} is not a ROS parameter value (bool, int, float, string or a list)"


def _flag(entry: dict, key: str, where: str) -> bool:
    value = entry.get(key, False)
    if not isinstance(value, bool):
        raise BringupError(f"{where}.{key} must be true or false, not {value!r}")
    return value


def _number(entry: dict, key: str, where: str, default: float, lo: float, hi: float, whole: bool) -> float:
    value = entry.get(key, default)
    ok = isinstance(value, int) if whole else isinstance(value, (int, float))
    if isinstance(value, bool) or not ok or not (lo <= value <= hi):
        kind = "a whole number" if whole else "a number of seconds"
        raise BringupError(f"{where}.{key} must be {kind} in [{lo:g}, {hi:g}], not {value!r}")
    return value


def parse_node(entry: Any, base_dir: pathlib.Path, index: int) -> NodeSpec:
    """Validate one ``nodes`` entry of a graph file and return its NodeSpec."""
    where = f"nodes[{index}]"
    if not isinstance(entry, dict):
        raise BringupError(f"{where} must be a mapping with keys {sorted(_NODE_KEYS)}")
    unknown = set(entry) - _NODE_KEYS
    if unknown:
        raise BringupError(f"{where} has unknown keys {sorted(unknown)}; valid keys are {sorted(_NODE_KEYS)}")
    for key in ("package", "executable"):
        if not isinstance(entry.get(key), str) or not entry[key]:
            raise BringupError(f"{where} needs a non-empty string '{key}'")
    spec = NodeSpec(package=entry["package"], executable=entry["executable"])
    spec.name = str(entry.get("name", "") or "")
    spec.namespace = str(entry.get("namespace", "") or "")
    if spec.name and not _NAME.match(spec.name):
        raise BringupError(
            f"{where}.name {spec.name!r} is not a ROS node name: letters, digits and '_', not starting with a digit"
        )
    tokens = [t for t in spec.namespace.strip("/").split("/") if spec.namespace.strip("/")]
    if any(not _NAME.match(t) for t in tokens) or "//" in spec.namespace:
        raise BringupError(
            f"{where}.namespace {spec.namespace!r} is not a ROS namespace: '/'-separated names of "
            "letters, digits and '_', none starting with a digit"
        )
    params = entry.get("parameters", []) or []
    if isinstance(params, (str, dict)):
        params = [params]
    for p in params:
        if isinstance(p, str):
            spec.parameter_files.append(str(resolve_path(p, base_dir)))
        elif isinstance(p, dict):
            for name, value in p.items():
                error = _parameter_error(name, value)
                if error:
                    raise BringupError(f"{where}.parameters: {error}")
            spec.parameters.update(p)
        else:
            raise BringupError(
                f"{where}.parameters entries must be file names or mappings, not {type(p).__name__}"
            )
    remaps = entry.get("remappings", {}) or {}
    if not isinstance(remaps, dict):
        raise BringupError(f"{where}.remappings must be a mapping from old name to new name")
    spec.remappings = {str(k): str(v) for k, v in remaps.items()}
    args = entry.get("arguments", []) or []
    if not isinstance(args, list):
        raise BringupError(f"{where}.arguments must be a list of strings")
    spec.arguments = [str(a) for a in args]
    spec.required = _flag(entry, "required", where)
    spec.respawn = _flag(entry, "respawn", where)
    spec.respawn_delay = float(_number(entry, "respawn_delay", where, 1.0, 0.0, 3600.0, whole=False))
    spec.max_restarts = int(_number(entry, "max_restarts", where, 5, 0, MAX_RESTARTS_LIMIT, whole=True))
    spec.one_shot = _flag(entry, "one_shot", where)
    if spec.one_shot and (spec.required or spec.respawn):
        raise BringupError(
            f"{where} is a one_shot: it exits when done, so it can be neither required nor respawned"
        )
    env = entry.get("env", {}) or {}
    if not isinstance(env, dict):
        raise BringupError(f"{where}.env must be a mapping")
    spec.env = {str(k): str(v) for k, v in env.items()}
    return spec


def load_graph(
    source: str | os.PathLike | list[dict], base_dir: str | os.PathLike | None = None
) -> list[NodeSpec]:
    """Read a graph file (or an already-parsed list of node entries) into NodeSpecs."""
    if isinstance(source, list):
        entries, base = source, pathlib.Path(base_dir or os.getcwd())
    else:
        path = pathlib.Path(source)
        if not path.is_file():
            raise BringupError(f"graph file '{path}' not found")
        try:
            doc = yaml.safe_load(path.read_text()) or {}
        except (OSError, UnicodeDecodeError, yaml.YAMLError) as exc:
            raise BringupError(f"graph file '{path}' is not valid YAML: {_one_line(exc)}") from exc
        if not isinstance(doc, dict) or not isinstance(doc.get("nodes"), list):
            raise BringupError(f"graph file '{path}' must be a mapping with a 'nodes' list")
        entries, base = doc["nodes"], path.parent
    try:
        specs = [parse_node(e, base, i) for i, e in enumerate(entries)]
    except BringupError as exc:
        if isinstance(source, list):
            raise
        raise BringupError(f"graph file '{source}': {exc}") from exc
    labels = [s.namespace.rstrip("/") + "/" + s.label for s in specs]
    dupes = {x for x in labels if labels.count(x) > 1}
    if dupes:
        raise BringupError(
            f"graph starts more than one node named {sorted(dupes)}; give each a distinct 'name'"
        )
    return specs


def node_names(text: str) -> list[str]:
    """``--only scoop_sim,scoop_tf``: the comma-separated node labels, each once, in order."""
    names = list(dict.fromkeys(t for t in (s.strip() for s in text.split(",")) if t))
    if not names:
        raise BringupError("give at least one node name (comma-separated, like scoop_sim,scoop_tf)")
    return names


def select_nodes(
    specs: list[NodeSpec], only: list[str] | None = None, exclude: list[str] | None = None
) -> list[NodeSpec]:
    """The part of a graph one computer runs: the nodes named in ``only`` (None: all), less those
    in ``exclude``, in file order. A node is named by its label (``name``, else its executable).

    Running ``--only X`` on one computer and ``--exclude X`` on the other starts every node of
    the graph exactly once, whatever else the file holds. BringupError if a name is not a node
    of the graph (a typo would silently leave a node out on both computers), or if nothing is left.
    """
    labels = [s.label for s in specs]
    for option, names in (("--only", only), ("--exclude", exclude)):
        unknown = [n for n in names or [] if n not in labels]
        if unknown:
            raise BringupError(f"{option}: {unknown} are not nodes of this graph; its nodes are {labels}")
    chosen = [s for s in specs if (only is None or s.label in only) and s.label not in (exclude or [])]
    if not chosen:
        raise BringupError(f"--only/--exclude leave no node of this graph to start (its nodes are {labels})")
    return chosen


def executable_path(package: str, executable: str) -> pathlib.Path:
    """Where ``ros2 run PACKAGE EXECUTABLE`` finds the program: ``<prefix>/lib/<package>/<exe>``."""
    from ament_index_python.packages import PackageNotFoundError, get_package_prefix

    try:
        prefix = pathlib.Path(get_package_prefix(package))
    except PackageNotFoundError as exc:
        raise BringupError(
            f"package '{package}' not found in AMENT_PREFIX_PATH (is the workspace sourced?)"
        ) from exc
    lib = prefix / "lib" / package
    path = lib / executable
    if not (path.is_file() and os.access(path, os.X_OK)):
        found = sorted(p.name for p in lib.iterdir() if os.access(p, os.X_OK)) if lib.is_dir() else []
        raise BringupError(f"package '{package}' has no executable '{executable}'; it has {found}")
    return path


def inline_parameter_file(spec: NodeSpec, directory: str | None = None) -> str | None:
    """Write a NodeSpec's inline parameters to a temporary ROS parameter file; None if none."""
    if not spec.parameters:
        return None
    fd, path = tempfile.mkstemp(prefix=f"{spec.label}-", suffix=".yaml", dir=directory)
    with os.fdopen(fd, "w") as f:
        yaml.safe_dump({"/**": {"ros__parameters": spec.parameters}}, f)
    return path


def ros_arguments(spec: NodeSpec, inline_file: str | None = None) -> list[str]:
    """The ``--ros-args`` part of a node's command line."""
    args = ["--ros-args"]
    if spec.name:
        args += ["-r", f"__node:={spec.name}"]
    if spec.namespace:
        args += ["-r", f"__ns:={'/' + spec.namespace.strip('/')}"]
    for f in spec.parameter_files:
        args += ["--params-file", f]
    if inline_file:
        args += ["--params-file", inline_file]
    for old, new in spec.remappings.items():
        args += ["-r", f"{old}:={new}"]
    return args


def command_line(spec: NodeSpec, inline_file: str | None = None) -> list[str]:
    """The full argv that starts a node, as ``ros2 run`` would."""
    return [
        str(executable_path(spec.package, spec.executable)),
        *spec.arguments,
        *ros_arguments(spec, inline_file),
    ]


def shell_command(spec: NodeSpec) -> str:
    """A shell line that starts the node exactly as the graph does, inline parameters included.

    Inline parameters become ``-p name:=value`` (YAML values) after the parameter files, so
    they override them as the graph's inline file does.
    """
    argv = command_line(spec)
    for name, value in spec.parameters.items():
        text = yaml.safe_dump(value, default_flow_style=True, width=10**6).strip()
        text = text.removesuffix("\n...").removesuffix("...").strip()
        argv += ["-p", f"{name}:={text}"]
    return " ".join(shlex.quote(a) for a in argv)
