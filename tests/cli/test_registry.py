"""activemount.cli.registry: the command table lists every command without importing a command
module; each command's module defines it."""

from __future__ import annotations

import subprocess
import sys


def test_command_table_is_what_the_commands_define():
    """``activemount --help`` lists the command table without importing a command module;
    each command's module defines it (parser and handler), and its docstring's first line is
    the table's summary."""
    import inspect

    from activemount.cli import build_parser, handler
    from activemount.cli.registry import COMMANDS, module_of

    def sub(ap, name):
        action = next(a for a in ap._actions if getattr(a, "choices", None)
                      and name in a.choices)
        return action.choices[name]

    listing = build_parser()
    for name, command in COMMANDS.items():
        assert name in module_of(name).COMMANDS, name
        assert inspect.getdoc(handler(name)).splitlines()[0] == command.summary, name
        own = build_parser(name)
        assert sub(own, name).description, name  # the docstring's paragraphs
        assert sub(listing, name).format_help() != sub(own, name).format_help()
    proc = subprocess.run([sys.executable, "-c", (
        "import sys\nfrom activemount.cli import build_parser\n"
        "from activemount.cli.registry import COMMANDS\n"
        "build_parser().format_help()\n"
        "print(sorted({c.module for c in COMMANDS.values()} & set(sys.modules)))")],
        capture_output=True, text=True, check=True)
    assert proc.stdout.strip() == "[]"
