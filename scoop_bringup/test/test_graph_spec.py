"""Graph files: parsing, validation errors, command lines as ros2 run would build them."""

from __future__ import annotations

import pathlib

import pytest
import yaml

from scoop_bringup.errors import BringupError
from scoop_bringup.graph_spec import command_line, inline_parameter_file, load_graph, node_names, select_nodes

CONFIG = pathlib.Path(__file__).resolve().parents[1] / "config"


def write(tmp_path, doc) -> pathlib.Path:
    path = tmp_path / "graph.yaml"
    path.write_text(yaml.safe_dump(doc))
    return path


def test_shipped_graphs_parse():
    graphs = list(CONFIG.glob("*.yaml"))
    assert graphs
    for path in graphs:
        specs = load_graph(path)
        assert specs, path
        for spec in specs:
            argv = command_line(spec)
            assert pathlib.Path(argv[0]).is_file()


def test_command_line_has_name_namespace_params_and_remaps(tmp_path):
    (tmp_path / "p.yaml").write_text("/**:\n  ros__parameters: {a: 1}\n")
    path = write(
        tmp_path,
        {
            "nodes": [
                {
                    "package": "scoop_bringup",
                    "executable": "echo_node",
                    "name": "e1",
                    "namespace": "robot",
                    "parameters": [
                        "p.yaml",
                        "package://scoop_description/config/cell.yaml",
                        {"feedback_count": 2},
                    ],
                    "remappings": {"~/out/ScoopAction": "/actions"},
                }
            ]
        },
    )
    (spec,) = load_graph(path)
    inline = inline_parameter_file(spec, str(tmp_path))
    argv = command_line(spec, inline)
    assert argv[0].endswith("lib/scoop_bringup/echo_node")
    assert argv[1:6] == ["--ros-args", "-r", "__node:=e1", "-r", "__ns:=/robot"]
    files = [argv[i + 1] for i, a in enumerate(argv) if a == "--params-file"]
    assert files[0] == str(tmp_path / "p.yaml")
    assert files[1].endswith("share/scoop_description/config/cell.yaml")
    assert yaml.safe_load(pathlib.Path(files[2]).read_text()) == {
        "/**": {"ros__parameters": {"feedback_count": 2}}
    }
    assert "~/out/ScoopAction:=/actions" in argv


@pytest.mark.parametrize(
    ("doc", "message"),
    [
        ({"nodes": [{"package": "scoop_bringup"}]}, "non-empty string 'executable'"),
        (
            {"nodes": [{"package": "scoop_bringup", "executable": "echo_node", "nmae": "x"}]},
            "unknown keys ['nmae']",
        ),
        (
            {"nodes": [{"package": "scoop_bringup", "executable": "echo_node", "parameters": ["nope.yaml"]}]},
            "not found",
        ),
        ({"nodes": [{"package": "no_such_pkg", "executable": "x"}]}, "package 'no_such_pkg' not found"),
        (
            {"nodes": [{"package": "scoop_bringup", "executable": "no_such_exe"}]},
            "has no executable 'no_such_exe'",
        ),
        ({"nodes": "x"}, "'nodes' list"),
        (
            {"nodes": [{"package": "scoop_bringup", "executable": "echo_node"}] * 2},
            "more than one node named",
        ),
    ],
)
def test_bad_graphs_get_clear_errors(tmp_path, doc, message):
    with pytest.raises(BringupError) as info:
        specs = load_graph(write(tmp_path, doc))
        for spec in specs:
            command_line(spec)
    assert message in str(info.value)


def test_launch_file_compiles():
    import py_compile

    py_compile.compile(str(CONFIG.parent / "launch" / "scoop.launch.py"), doraise=True)


ECHO = {"package": "scoop_bringup", "executable": "echo_node"}


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        ({"required": "no"}, "required must be true or false, not 'no'"),
        ({"respawn": "yes"}, "respawn must be true or false"),
        ({"name": "1node"}, "is not a ROS node name"),
        ({"name": "my-node"}, "is not a ROS node name"),
        ({"namespace": "/ro bot"}, "is not a ROS namespace"),
        ({"parameters": [{"a": {"b": 1}}]}, "dict is not a ROS parameter value"),
        ({"parameters": [{"a": None}]}, "NoneType is not a ROS parameter value"),
        ({"parameters": [{"a": [1, "x"]}]}, "one type"),
        ({"parameters": [{"a b": 1}]}, "not a ROS parameter name"),
        ({"max_restarts": -1}, "max_restarts must be a whole number in [0, 1000]"),
        ({"respawn_delay": "soon"}, "respawn_delay must be a number of seconds"),
    ],
)
def test_bad_node_entries_are_refused_naming_the_file(tmp_path, extra, message):
    path = write(tmp_path, {"nodes": [{**ECHO, **extra}]})
    with pytest.raises(BringupError) as info:
        load_graph(path)
    assert message in str(info.value) and str(path) in str(info.value), str(info.value)


def test_binary_files_are_refused_with_their_name(tmp_path):
    binary = tmp_path / "graph.yaml"
    binary.write_bytes(bytes(range(256)) * 4)
    with pytest.raises(BringupError, match=f"graph file '{binary}' is not valid YAML"):
        load_graph(binary)
    params = tmp_path / "p.yaml"
    params.write_bytes(bytes(range(256)) * 4)
    with pytest.raises(BringupError, match=f"parameter file '{params}' is not readable YAML"):
        load_graph(write(tmp_path, {"nodes": [{**ECHO, "parameters": ["p.yaml"]}]}))


def test_respawn_settings_parse():
    (spec,) = load_graph(
        [{**ECHO, "respawn": True, "respawn_delay": 0.5, "max_restarts": 3, "required": False}]
    )
    assert (spec.respawn, spec.respawn_delay, spec.max_restarts, spec.required) == (True, 0.5, 3, False)
    (spec,) = load_graph([ECHO])
    assert (spec.respawn, spec.max_restarts) == (False, 5)


def test_list_prints_inline_parameters(capsys):
    import shlex

    from scoop_bringup.launch_cli import main

    assert main(["sim_mission", "--list", "--domain-id", "7"]) == 0
    lines = capsys.readouterr().out.splitlines()
    scorer = next(shlex.split(line) for line in lines if "scoring_node" in line)
    assert scorer[-2:] == ["-p", "num_threads:=2"]
    volume = next(line for line in lines if "volume_node" in line)
    assert "-p opening.x_min:=-0.11" in volume


ARM_PC = {
    "sim_mission": ["scoop_sim", "scoop_arm_driver", "scoop_tf"],
    "real_cell": ["scoop_arm_driver", "scoop_tf"],
}


@pytest.mark.parametrize("graph", sorted(ARM_PC))
def test_only_here_and_exclude_there_start_every_node_once(graph):
    """The README's split: the arm PC runs --only ARM, the perception PC --exclude ARM."""
    specs = load_graph(CONFIG / f"{graph}.yaml")
    arm = select_nodes(specs, only=ARM_PC[graph])
    perception = select_nodes(specs, exclude=ARM_PC[graph])
    assert sorted(s.label for s in arm) == sorted(ARM_PC[graph])
    assert sorted(s.label for s in arm + perception) == sorted(s.label for s in specs)
    assert [s.label for s in perception] == [s.label for s in specs if s.label not in ARM_PC[graph]]
    assert "scoop_mission" in {s.label for s in perception}


def test_unknown_or_empty_selections_are_refused_naming_the_graphs_nodes():
    specs = load_graph(CONFIG / "sim_mission.yaml")
    with pytest.raises(
        BringupError, match=r"--only: \['scoop_simm'\] are not nodes of this graph.*scoop_sim"
    ):
        select_nodes(specs, only=["scoop_simm"])
    with pytest.raises(BringupError, match="--exclude"):
        select_nodes(specs, exclude=["arm_driver_node"])  # an executable, not the node's label
    with pytest.raises(BringupError, match="leave no node"):
        select_nodes(specs, only=["scoop_sim"], exclude=["scoop_sim"])
    assert node_names(" scoop_sim,,scoop_tf ,scoop_sim") == ["scoop_sim", "scoop_tf"]
    with pytest.raises(BringupError, match="at least one node"):
        node_names(",")


def test_launch_lists_only_its_part_and_checks_the_network_options(capsys):
    from scoop_bringup.launch_cli import main

    assert main(["sim_mission", "--list", "--only", "scoop_sim,scoop_tf"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert len(lines) == 2 and "sim_node" in lines[0] and "tf_node" in lines[1]
    assert main(["sim_mission", "--list", "--only", "scoop_tff"]) == 2
    assert "not nodes of this graph" in capsys.readouterr().err
    assert main(["sim_mission", "--list", "--interface", "10.0.0.1"]) == 2
    assert "--interface and --peers go together" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["sim_mission", "--list", "--interface", "127.0.0.1", "--peers", "10.0.0.2"])
    assert "loopback" in capsys.readouterr().err


def test_a_one_shot_is_neither_required_nor_respawned(tmp_path):
    entry = {"package": "scoop_bringup", "executable": "scoop_switch_controllers", "one_shot": True}
    (spec,) = load_graph(write(tmp_path, {"nodes": [entry]}))
    assert spec.one_shot and not spec.required and not spec.respawn
    (plain,) = load_graph(write(tmp_path, {"nodes": [{**entry, "one_shot": False}]}))
    assert not plain.one_shot
    for clash in ({"required": True}, {"respawn": True}):
        with pytest.raises(BringupError, match="one_shot"):
            load_graph(write(tmp_path, {"nodes": [{**entry, **clash}]}))
    with pytest.raises(BringupError, match="one_shot must be true or false"):
        load_graph(write(tmp_path, {"nodes": [{**entry, "one_shot": "yes"}]}))
