"""Shared test helpers."""

import pytest

from activemount.cli import main


def run(capsys, *argv):
    """Run the CLI in-process: ``code, stdout, stderr = run(capsys, "frf", "--json")``
    (argparse usage errors exit through SystemExit)."""
    try:
        code = main([str(a) for a in argv])
    except SystemExit as exc:
        code = exc.code
    out, err = capsys.readouterr()
    return code, out, err


@pytest.fixture
def cli(capsys):
    """:func:`run` bound to ``capsys``: ``code, stdout, stderr = cli("frf", "--json")``."""
    return lambda *argv: run(capsys, *argv)


def interrupt_at_chunk(monkeypatch, n):
    """Make the ``n``-th chunk evaluation in this process
    (``activemount.sweep.compute.evaluate_chunk``) raise KeyboardInterrupt, as Ctrl-C would;
    returns the real function, to put back."""
    from activemount.sweep import compute

    real, calls = compute.evaluate_chunk, {"n": 0}

    def interrupted(*a, **k):
        calls["n"] += 1
        if calls["n"] == n:
            raise KeyboardInterrupt
        return real(*a, **k)

    monkeypatch.setattr(compute, "evaluate_chunk", interrupted)
    return real
