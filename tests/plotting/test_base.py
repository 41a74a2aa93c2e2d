"""plotting.base: the one PlotResult, the Axes Layout and the one atomic savefig; the package
imports no result module and no matplotlib until a plot is drawn."""

import ast
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from activemount.errors import ActivemountError
from activemount.plotting.base import Layout, PlotResult, savefig

plt = pytest.importorskip("matplotlib.pyplot")
PLOTTING = Path(__file__).resolve().parents[2] / "src" / "activemount" / "plotting"
#: what plotting may import of the project: foundations and itself
ALLOWED = {"activemount.errors", "activemount.validation", "activemount.units",
           "activemount.atomic", "activemount.rigid_body"}


def _project_imports(path: Path) -> set:
    out = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.ImportFrom) and node.level:
            base = "activemount.plotting" if node.level == 1 else "activemount"
            mod = f"{base}.{node.module}" if node.module else base
            out |= {mod} if node.module else {f"{base}.{a.name}" for a in node.names}
        elif isinstance(node, ast.ImportFrom | ast.Import):
            names = [node.module] if isinstance(node, ast.ImportFrom) else \
                [a.name for a in node.names]
            out |= {n for n in names if n and n.split(".")[0] in ("activemount", "derivation")}
    return out


@pytest.mark.parametrize("path", sorted(PLOTTING.glob("*.py")), ids=lambda p: p.name)
def test_plotting_knows_no_result_module(path):
    """It duck-types the results it draws: nothing from model, control, timedomain, adaptive,
    orders, sweep, measured, studies or topologies."""
    bad = {m for m in _project_imports(path)
           if not m.startswith("activemount.plotting") and m not in ALLOWED}
    assert not bad, f"{path.name} imports {sorted(bad)}"


def test_importing_plotting_loads_no_matplotlib():
    code = ("import sys, activemount.plotting; "
            "assert not [m for m in sys.modules if m.startswith('matplotlib')]")
    subprocess.run([sys.executable, "-c", code], check=True, timeout=300)


def _figure():
    lay = Layout(None, (1, 2), (4, 2), "two")
    lay.axes[0, 0].plot([0, 1], [0, 1])
    lay.axes[0, 1].bar([0, 1], [1, 2])
    return lay


@pytest.mark.parametrize("suffix, magic", [(".png", b"\x89PNG"), (".svg", b"<?xml"),
                                           (".pdf", b"%PDF")])
def test_savefig_writes_the_format_of_the_suffix_atomically(tmp_path, suffix, magic):
    res = _figure().finish()
    try:
        out = tmp_path / "sub" / f"f{suffix}"
        assert savefig(res.figure, out) == out and res.savefig(out) == out
        assert out.read_bytes().startswith(magic)
        assert sorted(p.name for p in out.parent.iterdir()) == [out.name]  # no temp file left
    finally:
        plt.close(res.figure)


def test_a_failed_save_leaves_the_target_as_it_was(tmp_path, monkeypatch):
    res = _figure().finish()
    out = tmp_path / "f.png"
    out.write_bytes(b"old")

    def broken(*_a, **_k):
        raise RuntimeError("disk full")

    monkeypatch.setattr(res.figure, "savefig", broken)
    try:
        with pytest.raises(RuntimeError):
            savefig(res.figure, out)
    finally:
        plt.close(res.figure)
    assert out.read_bytes() == b"old" and [p.name for p in tmp_path.iterdir()] == ["f.png"]


def test_finish_collects_what_was_drawn_and_save_closes_a_new_figure(tmp_path):
    before = plt.get_fignums()
    lay = _figure()
    res = lay.finish(tmp_path / "f.png", {"note": 1})
    assert isinstance(res, PlotResult) and res.info == {"note": 1}
    assert res.axes.shape == res.lines.shape == (1, 2)
    assert len(res.lines[0, 0]) == 1 and len(res.lines[0, 1]) == 1  # a line; a bar container
    assert res.artists == [*res.lines[0, 0], *res.lines[0, 1]]
    assert plt.get_fignums() == before and (tmp_path / "f.png").stat().st_size > 0


def test_the_callers_axes_are_checked_and_kept(tmp_path):
    fig, axes = plt.subplots(1, 3)
    try:
        axes[0].plot([0, 1])  # the caller's own line is not reported as drawn
        with pytest.raises(ActivemountError, match=r"^ax: this plot draws on 2 matplotlib Axes "
                                                   r"\(two\); got 3 object"):
            Layout(axes, (1, 2), (4, 2), "two")
        lay = Layout(axes, (1, 2), (4, 2), "three in a column", need=3)
        assert lay.axes.shape == (3, 1) and not lay.created
        lay.suptitle("", "default only on a new figure")
        res = lay.finish(tmp_path / "f.png")
        assert res.figure is fig and res.artists == [] and fig._suptitle is None
        assert plt.fignum_exists(fig.number)
        assert np.array_equal(res.axes.ravel(), axes)
    finally:
        plt.close(fig)
