"""derivation.spec: the KernelSpec a template renders, typed, hashing what it renders."""

from __future__ import annotations

import importlib
import re

from derivation import render
from derivation.spec import Function, KernelSpec


def test_kernel_spec_is_typed_and_hashes_what_it_renders(models, tmp_path, monkeypatch):
    """The template input is a KernelSpec of Functions (inputs / intermediates / outputs);
    the derivation hash is a function of the derived code and the templates only."""
    import dataclasses

    spec = render.module_spec(models["paper-5dof"])
    assert isinstance(spec, KernelSpec)
    assert all(isinstance(f, Function) for f in spec.functions)
    coef = next(f for f in spec.functions if f.name == "coefficients_mck")
    # the parameters it reads, unpacked in PARAM_NAMES order from one slice of p
    assert len(coef.inputs) == 1 and coef.inputs[0].expr == "p[0:31]"
    assert re.findall(r"\w+", coef.inputs[0].target) == list(models["paper-5dof"].topology
                                                           .parameters)[:31]
    assert all(ln.comment for ln in coef.outputs)
    kern = importlib.import_module("activemount.generated.paper_5dof")
    assert spec.derivation_hash == kern.DERIVATION_HASH
    assert render.derivation_hash(spec) == spec.derivation_hash  # the hash field is excluded
    # another SymPy version alone changes nothing; another expression does
    assert render.derivation_hash(dataclasses.replace(spec, sympy_version="0.0")) == \
        spec.derivation_hash
    line = coef.outputs[5]
    other = dataclasses.replace(coef, outputs=coef.outputs[:5] + (
        dataclasses.replace(line, expr=line.expr + " + 1"),) + coef.outputs[6:])
    changed = dataclasses.replace(spec, functions=(other,) + spec.functions[1:])
    assert render.derivation_hash(changed) != spec.derivation_hash
    # ... and so does a template
    for f in render.TEMPLATE_DIR.iterdir():
        (tmp_path / f.name).write_bytes(f.read_bytes())
    (tmp_path / render.MACRO_TEMPLATE).write_text(
        (tmp_path / render.MACRO_TEMPLATE).read_text() + "{# edited #}\n")
    monkeypatch.setattr(render, "TEMPLATE_DIR", tmp_path)
    assert render.derivation_hash(spec) != spec.derivation_hash
