"""The library speaks of its fields, the command line of its flags.

A library caller (`urik_cli.solve`, `epsilon`, `parse_csv_text`, ...) gets errors that name the
field it passed and the value (``qdot_max must be positive ..., got -3``), never a ``--flag``
it did not type; the command line prints the same error with the flag (``--qdot-max``), through
the one table `cli.FLAGS`. A scan of the package's string literals keeps flags out of the
library's messages (a short allow-list, each entry with its reason)."""

from __future__ import annotations

import ast
import re
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from urik_cli import cli, errors
from urik_cli.cli import main
from urik_cli.deviation import deviate
from urik_cli.errors import OPTIONS, UrikError, opt, options_in
from urik_cli.paths import parse_csv_text
from urik_cli.pipeline import check_start
from urik_cli.robots import get_robot
from urik_cli.solver import SolveOptions
from urik_cli.tolerances import epsilon
from urik_cli.urscript import ExportOptions

PACKAGE = Path(errors.__file__).resolve().parent
ROBOT = get_robot("ur5e")
FLAG = re.compile(r"(?<![\w-])--[a-z][a-z-]*")
CSV = "t,x,y,z,rx,ry,rz\n0,0.3,0.1,0.3,0,0,0\n"

#: (what the caller does, field, the value's text in the message)
CALLS: list[tuple[str, Callable[[], object], str, str]] = [
    ("epsilon fc", lambda: epsilon(ROBOT, -1.0), "fc", "-1"),
    ("epsilon qdot_max", lambda: epsilon(ROBOT, qdot_max=-3.0), "qdot_max", "-3"),
    ("epsilon eps_wrist", lambda: epsilon(ROBOT, eps_wrist=-1.0), "eps_wrist", "-1"),
    ("SolveOptions history", lambda: SolveOptions(tol=epsilon(ROBOT), history=1), "history",
     "got 1"),
    ("parse_csv_text units", lambda: parse_csv_text(CSV, "p.csv", units="cm"), "units", "'cm'"),
    ("deviate max_deviation", lambda: deviate(ROBOT, np.eye(4)[None], None, -1.0),
     "max_deviation", "-1"),
    ("ExportOptions gain", lambda: ExportOptions(gain=50), "gain", "50"),
    ("check_start start_q", lambda: check_start(ROBOT, None, (0.0,) * 5), "start_q", "got 5"),
]


@pytest.mark.parametrize("call,field,value", [c[1:] for c in CALLS], ids=[c[0] for c in CALLS])
def test_library_errors_name_the_field_and_the_value(call, field: str, value: str) -> None:
    with pytest.raises(UrikError) as e:
        call()
    text = str(e.value)  # what a library caller sees: `render()` without flags
    assert re.search(rf"(?<![\w-]){field}(?![\w-])", text), text
    assert value in text, text
    assert not FLAG.search(text), text
    assert field in options_in(e.value.what + (e.value.fix or "") + (e.value.where or ""))
    flag = cli.FLAGS[field]
    assert flag in e.value.render(cli.FLAGS) and flag not in text


def test_the_command_line_prints_the_flags(capsys) -> None:
    """The same errors through `urik`: the flag, as docs/bad-inputs.md shows them."""
    with pytest.raises(SystemExit) as e:
        main(["epsilon", "--qdot-max", "-3"])
    err = capsys.readouterr().err
    assert e.value.code == 2
    assert "--qdot-max must be positive" in err and "got -3" in err
    assert "{opt:" not in err


def test_every_field_has_a_flag_and_unknown_fields_are_refused() -> None:
    assert set(cli.FLAGS) == set(OPTIONS)
    assert all(FLAG.fullmatch(f) for f in cli.FLAGS.values())
    with pytest.raises(ValueError):
        opt("qdotmax")


def _library_modules() -> list[Path]:
    """Every module below the command line (cli.py and render.py are the command line;
    streamer_program.py is a stand-alone program whose own argparse flags are its interface)."""
    top = {"cli.py", "render.py", "streamer_program.py"}
    return [p for p in sorted(PACKAGE.rglob("*.py"))
            if not (p.parent == PACKAGE and p.name in top)]


def _flag_literals(path: Path) -> list[tuple[int, str, str]]:
    """(line, flag, literal) of each ``--flag`` in a string literal that is not a docstring."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    docs = set()
    for node in ast.walk(tree):
        if isinstance(node, (ast.Module, ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
            body = node.body
            if body and isinstance(body[0], ast.Expr) and isinstance(body[0].value, ast.Constant):
                docs.add(id(body[0].value))
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Constant) and isinstance(node.value, str) and id(node) not in docs:
            out += [(node.lineno, m.group(), node.value) for m in FLAG.finditer(node.value)]
    return out


#: (module, literal fragment) a flag may stand in, and why.
ALLOWED = [
    # A cited command line, `urik solve ... --flag`: the way to produce the input asked for.
    ("urscript.py", "urik solve --calibration"),
    ("urscript.py", "(urik solve --fc 500)"),
    ("jointfile.py", "`urik solve --retime`"),
    ("plots.py", "`urik solve ... --out DIR`"),
    # Program text and other tools' command lines written into exported files.
    ("urscript.py", "program_stream.py --via raw"),
    ("urscript_text.py", "re-export with --fc"),
    ("ros2.py", "ros2 topic pub --once"),
    # Notes and warnings written into report.json / shown with the result: output content,
    # which this change must leave byte-identical (the start note, eps_source, notes).
    ("solver.py", "--start-indices"),
    ("solver.py", "--start-q"),
    ("tolerances.py", "given by --eps"),
    ("tolerances.py", "--qdot-max"),
    ("pipeline.py", "from --robot"),
    ("pipeline.py", "; --fc to change)"),
    ("pipeline.py", "(--base)"),
    ("paths/csvheader.py", "(--start-q overrides)"),
    ("paths/csvheader.py", "(--strict refuses columns"),
    ("paths/yamlpath.py", ": sampled at --fc "),
    ("paths/roscolumns.py", "pose in it from --base"),
    ("report/analysis.py", "solve with --retime to resample"),
    ("report/analysis.py", ", or with --fc "),
    ("paths/posepath.py", "--base puts the robot "),
    ("paths/posepath.py", "(read in --units "),
    ("paths/roscolumns.py", "Base frame; give --base (the robot"),
    ("urscript.py", "consider --decimate N "),
    ("urscript.py", "or --layout rtde"),
    ("plots.py", "deviated (--max-deviation)"),
    ("calibrated_path.py", "rad at most (--max-deviation "),
    ("pipeline.py", "--max-deviation "),
    ("pipeline.py", "--max-rotation-deviation "),
    ("pipeline.py", "not bounded (--max-rotation-deviat"),
    ("calibrated_path.py", ", --max-rotation-deviation "),
    ("pipeline.py", "nominal one): --max-deviation D may le"),
    # The command line's own switch for a bug report (a library caller has the traceback).
    ("report/document.py", "with --debug: it is a urik bug"),
    ("stream.py", "with --debug: it is a urik bug"),
]


def test_no_flag_in_a_library_message() -> None:
    """A ``--flag`` in a literal below the command line is refused unless allowed above (name
    the option with `errors.opt` instead); an allowed entry that no longer occurs is stale."""
    found = {(str(p.relative_to(PACKAGE)), line, flag, lit)
             for p in _library_modules() for line, flag, lit in _flag_literals(p)}
    bad = [f"{m}:{line}: {flag} in {lit[:70]!r}" for m, line, flag, lit in sorted(found)
           if not any(m == am and frag in lit and flag in frag for am, frag in ALLOWED)]
    assert not bad, "\n".join(bad)
    stale = [(am, frag) for am, frag in ALLOWED
             if not any(m == am and frag in lit for m, _, _, lit in found)]
    assert not stale, stale


def test_opt_names_are_known_fields() -> None:
    """Every ``opt("...")`` in the package names a field of `OPTIONS` (checked statically: a
    typo would otherwise raise only when the message is built)."""
    names = set()
    for p in _library_modules():
        for node in ast.walk(ast.parse(p.read_text(encoding="utf-8"))):
            if (isinstance(node, ast.Call) and isinstance(node.func, ast.Name)
                    and node.func.id == "opt" and node.args
                    and isinstance(node.args[0], ast.Constant)):
                names.add(node.args[0].value)
    assert names and names <= OPTIONS, names - OPTIONS
