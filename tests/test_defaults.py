"""Every default comes from `urik_cli.defaults`: the library's signatures and the command line's
options agree with it (change a default there and every mode follows; a literal left behind
fails here)."""

from __future__ import annotations

import dataclasses
import inspect

import pytest

from urik_cli import cli, defaults, paths, pipeline, robots, solver, stream, tolerances, urscript

#: (callable or dataclass, parameter) -> the default it must take.
LIBRARY = [
    (paths.load_path, "units", defaults.UNITS), (paths.load_path, "angles", defaults.ANGLES),
    (paths.read_csv_path, "fc", defaults.FC), (paths.parse_csv_text, "fc", defaults.FC),
    (tolerances.epsilon, "fc", None),  # (the robot's rate, `Robot.fc`, as solve takes it)
    (stream.Streamer, "fc", None),  # (the robot's rate, `Robot.fc`, as solve takes it)
    (stream.Streamer, "select", defaults.SELECT), (stream.Streamer, "history", defaults.HISTORY),
    (solver.SolveOptions, "strategy", defaults.STRATEGY),
    (solver.SolveOptions, "select", defaults.SELECT),
    (solver.SolveOptions, "history", defaults.HISTORY),
    (pipeline.SolveRequest, "units", defaults.UNITS),
    (pipeline.SolveRequest, "history", defaults.HISTORY),
    (urscript.ExportOptions, "lookahead", defaults.LOOKAHEAD),
    (urscript.ExportOptions, "gain", defaults.GAIN),
    (urscript.ExportOptions, "layout", defaults.LAYOUT),
]


def _default(obj, name: str):
    if dataclasses.is_dataclass(obj):
        return {f.name: f.default for f in dataclasses.fields(obj)}[name]
    return inspect.signature(obj).parameters[name].default


@pytest.mark.parametrize("obj,name,want", LIBRARY,
                         ids=[f"{o.__name__}.{n}" for o, n, _ in LIBRARY])
def test_library_defaults_come_from_defaults(obj, name: str, want) -> None:
    assert _default(obj, name) == want


#: command -> {option parameter: default}
CLI = {
    "fk": {"robot": defaults.ROBOT, "units": defaults.UNITS, "angles": defaults.ANGLES},
    # fc None: the robot's servo rate (`robots.Robot.fc`, FC or FC_CB3)
    "ik": {"robot": defaults.ROBOT, "fc": None},
    "epsilon": {"robot": defaults.ROBOT, "fc": None},
    "solve": {"strategy": defaults.STRATEGY, "select": defaults.SELECT,
              "history": defaults.HISTORY, "units": defaults.UNITS},
    "export_urscript": {"lookahead": defaults.LOOKAHEAD, "gain": defaults.GAIN,
                        "decimate": defaults.DECIMATE, "layout": defaults.LAYOUT,
                        "approach_speed": defaults.APPROACH_SPEED},
    "stream": {"fc": None, "select": defaults.SELECT, "history": defaults.HISTORY},
}


@pytest.mark.parametrize("command", sorted(CLI))
def test_cli_defaults_come_from_defaults(command: str) -> None:
    params = inspect.signature(getattr(cli, command)).parameters
    for name, want in CLI[command].items():
        assert params[name].default == want, (command, name)


def test_builtin_robots_take_the_controller_rate() -> None:
    """CB3 arms servo at FC_CB3, the others at FC (the one rule, `defaults.fc_of`)."""
    for name, r in robots.BUILTIN.items():
        want = defaults.FC_CB3 if name in defaults.CB3_ROBOTS else defaults.FC
        assert r.fc == want, name
    assert set(defaults.CB3_ROBOTS) <= set(robots.BUILTIN)
    assert robots.get_robot(defaults.ROBOT).name == defaults.ROBOT


@pytest.mark.parametrize(("robot", "fc"), [("ur5", defaults.FC_CB3), ("ur5e", defaults.FC)])
def test_epsilon_and_ik_default_to_the_robots_servo_rate(capsys, robot, fc) -> None:
    """`urik epsilon/ik -r ur5` judge at the CB3's 125 Hz, as solve does (not 500 Hz)."""
    import json

    docs = []
    for args in (["epsilon"], ["ik", "--pose", "0.3,-0.2,0.4,3.1416,0,0"]):
        with pytest.raises(SystemExit) as e:
            cli.main([*args, "-r", robot, "--json"])
        assert e.value.code == 0
        docs.append(json.loads(capsys.readouterr().out))
    assert docs[0]["fc"] == fc
    assert docs[1]["eps"] == docs[0]["eps"]
    with pytest.raises(SystemExit):
        cli.main(["epsilon", "-r", robot, "--fc", str(fc), "--json"])
    assert json.loads(capsys.readouterr().out) == docs[0]


def test_library_epsilon_defaults_to_the_robots_servo_rate() -> None:
    """`tolerances.epsilon(robot)` judges at the robot's controller rate, as the commands do
    (it took 500 Hz for every robot: eps 4x too small for a CB3)."""
    for name, fc in (("ur5", defaults.FC_CB3), ("ur5e", defaults.FC)):
        r = robots.get_robot(name)
        tol = tolerances.epsilon(r)
        assert tol.fc == fc and tol.eps == tolerances.epsilon(r, fc).eps
