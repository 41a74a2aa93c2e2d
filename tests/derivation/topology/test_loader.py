"""derivation.topology.loader: topology files loaded and validated; malformed, hostile or
fuzzed files are one-line errors and nothing in a file executes code; parameter defaults."""

from __future__ import annotations

import copy
import json
import tomllib
from pathlib import Path

import pytest
from conftest import BASE, edit

from derivation.model import derive
from derivation.render import TOPOLOGY_DIR
from derivation.topology import TopologyError, load_topology

# --- malformed topology files -----------------------------------------------------------------

BASE_TEXT = (TOPOLOGY_DIR / "paper-5dof.toml").read_text(encoding="utf-8")


def _edit(old: str, new: str, text: str = BASE_TEXT) -> str:
    assert text.count(old) == 1, f"edit anchor {old!r} not unique"
    return text.replace(old, new)


DISCONNECTED = _edit(
    '[points]\n',
    '[[bodies]]\nname = "loose"\nmass = "m_1"\ndofs = { z = "eps_loose" }\n\n'
    '[points]\nloose_p = { body = "loose" }\n',
    _edit('dof_order = ["eps_1z", "eps_2z", "eps_ac1z", "theta_1y", "theta_2y"]',
          'dof_order = ["eps_1z", "eps_2z", "eps_ac1z", "theta_1y", "theta_2y", "eps_loose"]',
          _edit('names = ["P1", "P2", "eps_ac1z", "P4", "P5_vert"]',
                'names = ["P1", "P2", "eps_ac1z", "P4", "P5_vert", "eps_loose"]')),
)


MALFORMED = {
    "unknown_body": (_edit('src_m1 = { body = "source", x = "l_s1" }',
                           'src_m1 = { body = "sourse", x = "l_s1" }'), ["sourse", "src_m1"]),
    "unknown_point": (_edit('a = "src_m1"\nb = "rcv_m1"', 'a = "src_m1"\nb = "rcv_mX"'),
                      ["rcv_mX", "mount_1"]),
    "disconnected_body": (DISCONNECTED, ["loose"]),
    "unknown_kind": (_edit('l_r5 = { kind = "length"', 'l_r5 = { kind = "lengths"'),
                     ["l_r5", "lengths"]),
    "undeclared_output_name": (_edit('P1 = "uz(src_m1)"', 'P1 = "uz(src_m1) + foo * theta_1y"'),
                               ["foo", "P1"]),
    "cubic_output": (_edit('P1 = "uz(src_m1)"', 'P1 = "uz(src_m1) * theta_1y**2"'),
                     ["P1", "3"]),
    "base_not_a_name": (_edit('name = "paper-5dof"', 'name = "paper-5dof"\nbase = "a b"'),
                        ["base", "a b"]),
    "base_is_itself": (_edit('name = "paper-5dof"', 'name = "paper-5dof"\nbase = "paper-5dof"'),
                       ["base", "paper-5dof"]),
}


def test_disconnected_fixture_is_valid_toml():
    import tomllib

    raw = tomllib.loads(DISCONNECTED)
    assert [b["name"] for b in raw["bodies"]][-1] == "loose"
    assert raw["dof_order"][-1] == "eps_loose"


@pytest.mark.parametrize("case", list(MALFORMED))
def test_malformed_topology(tmp_path, case):
    text, names = MALFORMED[case]
    path = tmp_path / f"{case}.toml"
    path.write_text(text, encoding="utf-8")
    with pytest.raises(TopologyError) as info:
        derive(load_topology(path))
    msg = str(info.value)
    assert "\n" not in msg, msg
    assert path.name in msg, msg
    for n in names:
        assert n in msg, f"{n!r} not in {msg!r}"


def test_unmodified_copy_loads(tmp_path):
    path = tmp_path / "ok.toml"
    path.write_text(BASE_TEXT, encoding="utf-8")
    assert derive(load_topology(path)).n == 5


POWERTRAIN = TOPOLOGY_DIR / "powertrain-3d.toml"


def write(tmp_path: Path, text: str, name: str = "t.toml") -> Path:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


# --- the planar paper files ------------------------------------------------------------------

PLANAR = ("paper", "paper-5dof", "both-active")


def _table1() -> dict:
    """Table 1 with units, wherever the runtime keeps it (moving to a studies package)."""
    try:
        from activemount.studies.hong2024 import table1
    except ImportError:
        from activemount.params import table1
    return table1()


@pytest.mark.parametrize("name", PLANAR)
def test_planar_defaults_equal_table1(name):
    from activemount.params import to_si

    topo = load_topology(TOPOLOGY_DIR / f"{name}.toml")
    raw = _table1()
    assert set(topo.defaults) == set(topo.parameters)
    for p, kind in topo.parameters.items():
        assert topo.defaults[p] == to_si(raw[p], kind, p), p
    assert topo.defaults["I_1"] == pytest.approx(0.033402, rel=1e-15)
    assert topo.defaults["k_m1z"] == pytest.approx(5.46e6, rel=1e-15)


def test_base_fixture_loads(tmp_path):
    m = derive(load_topology(write(tmp_path, BASE)))
    assert m.n == 6 and m.input_names == ["F"]


BAD = {
    "axes_not_orthonormal": (edit("[0, 1, 0], [0, 0, 1]]", "[0, 1, 0.001], [0, 0, 1]]"),
                             ["elements.mount.axes", "orthonormal"]),
    "axes_not_3x3": (edit("[0, 1, 0], [0, 0, 1]]", "[0, 1, 0]]"), ["elements.mount.axes"]),
    "axes_with_length": (edit('k = { kind = "stiffness", default = "100 N/mm" }',
                              'k = { kind = "stiffness", default = "100 N/mm" }\n'
                              'a = { kind = "length", default = 1.0 }',
                              edit("[[1, 0, 0],", '[["a", 0, 0],')),
                         ["elements.mount.axes", "'a'", "angle"]),
    "impossible_inertia_triangle": (edit('zz = "J" }', 'zz = "3*J" }'),
                                    ["bodies.body.inertia", "J_xx + J_yy", "J_zz"]),
    "inertia_not_positive_definite": (edit('zz = "J" }', 'zz = "J", xy = "2*J" }'),
                                      ["bodies.body.inertia", "positive definite"]),
    "impossible_inertia_symbolic": (
        edit('J = { kind = "inertia", default = 0.2 }', 'J = "inertia"',
             edit('zz = "J" }', 'zz = "3*J" }')),
        ["bodies.body.inertia", "every value"]),
    "negative_mass_default": (edit("default = 10.0", "default = -10.0"),
                              ["parameters.m.default", "> 0"]),
    "scalar_inertia_three_rotations": (edit('inertia = { xx = "J", yy = "J", zz = "J" }',
                                            'inertia = "J"'),
                                       ["bodies.body", "scalar inertia", "3"]),
    "unknown_dof_axis": (edit('roll = "rx"', 'twist = "rx"'), ["bodies.body.dofs", "twist"]),
    "unknown_dof_in_load": (edit('point = "p"\ndirection = "z"', 'dof = "e_x"'),
                            ["excitations.F.dof", "e_x", "ex"]),
    "unknown_dof_in_order": (edit('[parameters]', 'dof_order = ["ex", "ey", "ez", "rx", "ry", '
                                                  '"rzz"]\n[parameters]'),
                             ["dof_order", "rzz"]),
    "direction_not_unit": (edit('direction = "z"', "direction = [0, 0.5, 0.5]"),
                           ["excitations.F.direction", "unit"]),
    "direction_word": (edit('direction = "z"', 'direction = "up"'), ["excitations.F.direction"]),
    "attribute_access": (edit('mass = "m"', 'mass = "m.__class__"'),
                         ["bodies.body.mass", "attribute access"]),
    "dunder_name": (edit('mass = "m"', 'mass = "__builtins__"'),
                    ["bodies.body.mass", "underscore"]),
    "undeclared": (edit('mass = "m"', 'mass = "m2"'), ["bodies.body.mass", "m2", "[parameters]"]),
    "unknown_output_point": (edit('P = "uz(p)"', 'P = "uz(q)"'), ["outputs.P", "'q'"]),
    "uz_outside_outputs": (edit('mass = "m"', 'mass = "uz(p)"'), ["bodies.body.mass", "outputs"]),
    "reserved_parameter_name": (edit('k = { kind', 'pi = { kind', edit('kx = "k"', 'kx = "pi"')),
                                ["parameters", "'pi'", "reserved"]),
    "point_name_not_identifier": (edit('p = { body', '"p q" = { body'), ["points", "identifier"]),
    "output_name_quote": (edit('P = "uz(p)"', '"P\\"x" = "uz(p)"'), ["outputs", "identifier"]),
    "description_quote": (edit('description = "one rotated mount"',
                               'description = "say \\"hi\\""'), ["description", "quotes"]),
    "description_newline": (edit('description = "one rotated mount"',
                                 'description = "a\\nimport os"'), ["description", "control"]),
    "description_triple_quote": (edit('description = "one rotated mount"',
                                      "description = '''x\"\"\"; import os; \"\"\"'''"),
                                 ["description", "quotes"]),
    "label_newline": (BASE + '[labels]\nP = "a\\nb"\n', ["labels.P"]),
    "label_unknown": (BASE + '[labels]\nQ = "a"\n', ["labels", "Q"]),
    "default_pint_bomb": (edit('default = "100 N/mm"', 'default = "9**9**9 N/mm"'),
                          ["parameters.k.default", "cannot read"]),
    "default_not_number": (edit('default = "100 N/mm"', 'default = [1, 2]'),
                           ["parameters.k.default"]),
    "default_wrong_unit": (edit('default = "100 N/mm"', 'default = "100 kg"'),
                           ["parameters.k.default"]),
    "unknown_kind": (edit('kind = "stiffness"', 'kind = "stiffnes"'), ["parameters.k", "stiffnes"]),
    "topology_name": (edit('name = "base"', 'name = "a b\\nc"'), ["name"]),
    "no_excitation": (edit('[[excitations]]\nname = "F"\npoint = "p"\ndirection = "z"\n', ""),
                      ["excitations"]),
    "load_two_kinds": (edit('point = "p"\ndirection = "z"', 'point = "p"\ndof = "ex"'),
                       ["excitations.F", "exactly one"]),
    "element_same_point": (edit('b = "ground"', 'b = "p"'), ["elements.mount", "same point"]),
}


@pytest.mark.parametrize("case", list(BAD))
def test_bad_file_one_line_error(tmp_path, case):
    text, needles = BAD[case]
    path = write(tmp_path, text, f"{case}.toml")
    with pytest.raises(TopologyError) as info:
        derive(load_topology(path))
    msg = str(info.value)
    assert "\n" not in msg and len(msg) < 400, msg
    assert msg.startswith(f"{path.name}: "), msg
    for needle in needles:
        assert needle in msg, f"{needle!r} not in {msg!r}"


# --- nothing in a file can execute code ------------------------------------------------------

def _marker_variants(marker: Path) -> list[str]:
    m = str(marker)
    return [
        f"__import__('os').system('touch {m}') + m",
        f"m + __import__('os').system('touch {m}')",
        f"().__class__.__base__.__subclasses__()[0]('touch {m}')",
        f"(lambda: __import__('os').system('touch {m}'))()",
        f"f'{{__import__(\"os\").system(\"touch {m}\")}}'",
        f"eval(\"__import__('os').system('touch {m}')\")",
        f"exec('open(\"{m}\", \"w\")')",
        f"open('{m}', 'w')",
        f"[__import__('os').system('touch {m}') for _ in (1,)]",
        f"m if __import__('os').system('touch {m}') else m",
        f"sqrt.__globals__['__builtins__']['__import__']('os').system('touch {m}')",
        f"Symbol('x').__class__.__init__.__globals__['os'].system('touch {m}')",
        f"S('__import__(\"os\").system(\"touch {m}\")')",
    ]


@pytest.mark.parametrize("field", ["mass", "offset", "stiffness", "axes", "direction", "output",
                                   "inertia"])
def test_no_expression_executes_code(tmp_path, field):
    marker = tmp_path / "pwned"
    for k, evil in enumerate(_marker_variants(marker)):
        q = json.dumps(evil)  # a TOML basic string is a JSON string
        anchors = {"mass": ('mass = "m"', f"mass = {q}"),
                   "offset": ("x = 0.1, y = 0.0", f"x = {q}, y = 0.0"),
                   "stiffness": ('kz = "k"', f"kz = {q}"),
                   "axes": ("[[1, 0, 0],", f"[[{q}, 0, 0],"),
                   "direction": ('direction = "z"', f"direction = [0, 0, {q}]"),
                   "output": ('P = "uz(p)"', f"P = {q}"),
                   "inertia": ('xx = "J"', f"xx = {q}")}
        path = write(tmp_path, edit(*anchors[field]), f"evil{k}.toml")
        with pytest.raises(TopologyError) as info:
            derive(load_topology(path))
        msg = str(info.value)
        assert "\n" not in msg and msg.startswith(f"{path.name}: "), msg
        assert len(msg) < 400, msg
        assert not marker.exists(), f"{evil!r} ran"


def test_topology_path_with_newline_is_one_line(tmp_path):
    path = write(tmp_path, BASE, "a\nb.toml")
    with pytest.raises(TopologyError) as info:
        load_topology(path)
    assert "\n" not in str(info.value)


def test_shipped_files_parse_as_toml():
    files = sorted(TOPOLOGY_DIR.glob("*.toml"))
    assert POWERTRAIN in files and len(files) >= 4
    for f in files:
        raw = tomllib.loads(f.read_text(encoding="utf-8"))
        load_topology(f)
        assert raw["name"] == f.stem


def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int | float):
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    return "{ " + ", ".join(f"{json.dumps(k)} = {_toml_value(x)}" for k, x in v.items()) + " }"


def _leaves(node, path=()):
    if isinstance(node, dict):
        for k, v in node.items():
            yield from _leaves(v, path + (k,))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            yield from _leaves(v, path + (i,))
    yield path


HOSTILE_VALUES = [[1], {}, {"x": 1}, True, 5, -1.5, "", "x", "ground", "__class__", [[]],
                  "1/0", "nan", float("inf")]


FUZZ_BASE = edit("[points]\n", '[points]\np2 = { body = "body", x = -0.1, y = 0.3 }\n',
                 edit("[parameters]", 'dof_order = ["ex", "ey", "ez", "rx", "ry", "rz"]\n'
                                      "[parameters]")) + """
[[excitations]]
name = "T"
body = "body"
direction = [0.6, 0, "0.8"]
[[actuators]]
name = "fa"
element = "mount"
direction = "x"
[[actuators]]
name = "fb"
a = "p"
b = "p2"
direction = "y"
[labels]
P = "vertical at p"
[mount_coordinates]
names = ["ex", "ey", "P", "rx", "ry", "rz"]
"""

def test_fuzz_base_loads(tmp_path):
    m = derive(load_topology(write(tmp_path, FUZZ_BASE)))
    assert m.input_names == ["F", "T", "fa", "fb"] and m.T is not None


def test_every_field_with_a_wrong_type_is_a_one_line_error(tmp_path):
    """Replace every node of a valid file by hostile values of other types: the loader and
    derive either accept the file or raise a one-line TopologyError, nothing else."""
    base = tomllib.loads(FUZZ_BASE)
    outcomes = {"ok": 0, "error": 0}
    for k, path in enumerate(_leaves(base)):
        if not path:
            continue
        for j, bad in enumerate(HOSTILE_VALUES):
            raw = copy.deepcopy(base)
            node = raw
            for key in path[:-1]:
                node = node[key]
            node[path[-1]] = bad
            text = "\n".join(f"{json.dumps(key)} = {_toml_value(v)}" for key, v in raw.items())
            f = write(tmp_path, text, f"h{k}_{j}.toml")
            try:
                derive(load_topology(f))
                outcomes["ok"] += 1
            except TopologyError as exc:
                assert "\n" not in str(exc) and str(exc).startswith(f"{f.name}: "), str(exc)
                outcomes["error"] += 1
    assert outcomes["error"] > 200 and outcomes["ok"] > 5, outcomes
