"""activemount.cli.parsing: one-line argument errors, the error line, and a command line whose
first answers (``--help``, ``--version``, an unknown command) load neither numpy nor numba."""

import subprocess
import sys

import pytest

from activemount.cli.parsing import Parser, PlotFailed, fail
from activemount.errors import ActivemountError


def test_parser_errors_are_one_line_exit_2(capsys):
    p = Parser(prog="activemount x")
    p.add_argument("--n", type=int)
    with pytest.raises(SystemExit) as exc:
        p.parse_args(["--n"])
    err = capsys.readouterr().err
    assert exc.value.code == 2 and err.count("\n") == 1
    assert err.startswith("activemount x: error: argument --n: expected one argument")
    assert "write it as --option=VALUE" in err and err.rstrip().endswith("(see --help)")
    with pytest.raises(SystemExit):
        p.parse_args(["--n=--"])  # argparse would drop the value and skip the type check
    assert "'--' is not a value" in capsys.readouterr().err


def test_fail_prints_one_error_line(capsys):
    assert fail("x: wrong; fix it") == 2
    assert capsys.readouterr().err == "activemount: error: x: wrong; fix it\n"
    assert issubclass(PlotFailed, ActivemountError)


@pytest.mark.parametrize("argv", [["--help"], ["--version"], ["no-such-command"]])
def test_first_answers_load_neither_numpy_nor_numba(argv):
    code = ("import sys, runpy\n"
            f"sys.argv = ['activemount', *{argv!r}]\n"
            "try:\n    runpy.run_module('activemount', run_name='__main__')\n"
            "except SystemExit as exc:\n    code = exc.code\n"
            "print(code, 'numba' in sys.modules, 'numpy' in sys.modules)\n")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          check=True)
    status, numba, numpy = proc.stdout.split()[-3:]
    assert (numba, numpy) == ("False", "False")
    assert status == ("2" if argv == ["no-such-command"] else "0")
