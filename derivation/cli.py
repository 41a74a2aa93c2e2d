"""The command line of the symbolic side: ``python -m derivation [--check]`` renders
generated/ (or checks that it is current), ``python -m derivation render FILE`` prints one
topology file's module (what the runtime runs for a user's file, in a child process).
"""

from __future__ import annotations

import argparse
import sys

from .render import render_all, render_file, stale_files, write_generated
from .topology import TopologyError


def render_main(argv) -> int:
    """``python -m derivation render FILE``.

    The generated module of one topology file on standard output (exit 0), or one line on
    standard error naming the file and field (exit 2).

    Parameters
    ----------
    argv : list of str
        The arguments after ``render``.

    Returns
    -------
    int
        The exit code.
    """
    ap = argparse.ArgumentParser(prog="python -m derivation render",
                                 description="Derive one topology file and print its module.")
    ap.add_argument("file", help="the topology .toml file")
    args = ap.parse_args(argv)
    try:
        _, text = render_file(args.file)
    except TopologyError as exc:
        print(" ".join(str(exc).split()), file=sys.stderr)
        return 2
    sys.stdout.write(text)
    return 0


def main(argv=None) -> int:
    """``python -m derivation``: render generated/ (``--check``: exit 1 with a diff if stale;
    ``render FILE``: :func:`render_main`).

    Parameters
    ----------
    argv : list of str, optional
        The arguments (default ``sys.argv[1:]``).

    Returns
    -------
    int
        The exit code: 0, 1 (stale), 2 (a malformed shipped topology).
    """
    argv = sys.argv[1:] if argv is None else list(argv)
    if argv[:1] == ["render"]:
        return render_main(argv[1:])
    ap = argparse.ArgumentParser(prog="python -m derivation",
                                 description="Derive every topology and render generated/ "
                                             "(`render FILE`: one file's module on stdout).")
    ap.add_argument("--check", action="store_true",
                    help="do not write; exit 1 and print a diff if generated/ is stale")
    args = ap.parse_args(argv)
    try:
        files = render_all()
    except TopologyError as exc:
        print(f"derive: error: {exc}", file=sys.stderr)
        return 2
    if args.check:
        stale = stale_files(files)
        for diff in stale.values():
            sys.stdout.write(diff)
        if stale:
            print(f"generated/ is stale ({', '.join(sorted(stale))}); run `make derive`",
                  file=sys.stderr)
            return 1
        print("generated/ is up to date")
        return 0
    written, removed = write_generated(files)
    for rel in written:
        print(f"wrote {rel}")
    for rel in removed:
        print(f"removed {rel}")
    return 0
