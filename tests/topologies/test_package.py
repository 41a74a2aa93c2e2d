"""activemount.topologies: the shipped topologies listed by name; what the results of a
topology file record of it (issue 26: a file's results carry its path and content hash)."""

from __future__ import annotations

import hashlib
import json

import numpy as np
import pytest
import xarray as xr
from conftest import TINY, TOPOLOGIES

from activemount import Model
from activemount.topologies import file_identity, kernels
from activemount.topologies.files import CACHE_ENV


def test_topologies_listed():
    assert {"paper", "paper-5dof", "both-active"} <= set(TOPOLOGIES)


def test_a_shipped_topology_records_no_file():
    assert file_identity("paper-5dof", kernels("paper-5dof")) == {}
    assert Model("paper-5dof").topology_file == {}
    doc = Model("paper-5dof").frequency_response(30.0).to_dict()
    assert "topology_file" not in doc and "topology_sha256" not in doc


def test_every_result_of_a_topology_file_records_its_path_and_sha256(cli, tmp_path, monkeypatch):
    """info, response, frf, export, simulate, sweep: the JSON (right after ``topology``), the
    netCDF attributes and the sweep store's attributes carry the file's absolute path and the
    sha256 of its bytes (recomputed here with hashlib); two files of the same content at two
    paths share one derived module but each records its own path."""
    monkeypatch.setenv(CACHE_ENV, str(tmp_path / "cache"))
    monkeypatch.chdir(tmp_path)
    p = tmp_path / "ident.toml"
    p.write_text(TINY.replace("a test topology", "an identity test topology"), encoding="utf-8")
    want = {"topology_file": str(p), "topology_sha256": hashlib.sha256(p.read_bytes()).hexdigest()}
    rel = "ident.toml"  # given relative: recorded absolute

    def run_json(*argv):
        code, out, err = cli(*argv, "--json")
        assert code == 0, err
        doc = json.loads(out)
        keys = list(doc)
        assert keys[:3] == ["topology", "topology_file", "topology_sha256"], keys[:4]
        assert doc["topology"] == "tiny-user"
        assert {k: doc[k] for k in want} == want
        return doc

    run_json("info", "--topology", rel)
    run_json("response", "--topology", rel, "--freq", "30")
    run_json("frf", "--topology", rel, "--freq", "5:50:4", "--out", "f.nc")
    run_json("export", "--topology", rel, "--out", "e.json")
    run_json("simulate", "--topology", rel, "--freq", "30")
    run_json("sweep", "--topology", rel, "--vary", "k_1=1e5:2e5:2", "--freq", "10:20:2",
             "--out", "s.zarr", "--table", "none")
    run_json("sweep", "--topology", rel, "--vary", "k_1=1e5:2e5:2", "--freq", "10:20:2",
             "--out", "s.nc", "--table", "none")
    exported = json.loads((tmp_path / "e.json").read_text())
    assert {k: exported[k] for k in want} == want
    attrs = Model(rel).frequency_response([10.0, 30.0]).to_xarray().attrs  # the API's dataset
    assert {k: attrs[k] for k in want} == want
    for name in ("f.nc", "s.nc"):
        with xr.open_dataset(tmp_path / name) as ds:
            assert ds.attrs["topology"] == "tiny-user"
            assert {k: ds.attrs[k] for k in want} == want, name
    zattrs = json.loads((tmp_path / "s.zarr" / ".zattrs").read_text())
    assert {k: zattrs[k] for k in want} == want

    # the same content elsewhere: the same module, its own path
    q = tmp_path / "sub" / "copy.toml"
    q.parent.mkdir()
    q.write_bytes(p.read_bytes())
    a, b = Model(str(p)), Model(str(q))
    assert a.kernels.TOPOLOGY_FILE_SHA256 == b.kernels.TOPOLOGY_FILE_SHA256
    assert b.topology_file == {**want, "topology_file": str(q)}
    # and an edit is another hash
    p.write_text(TINY.replace("20 kg", "21 kg"), encoding="utf-8")
    edited = Model(str(p)).topology_file
    assert edited["topology_file"] == str(p) and edited["topology_sha256"] != want["topology_sha256"]
    assert edited["topology_sha256"] == hashlib.sha256(p.read_bytes()).hexdigest()
    assert np.isfinite(Model(str(p)).M).all()


@pytest.mark.parametrize("argv", [("info",), ("response", "--freq", "30")])
def test_a_shipped_topology_prints_what_it_printed(cli, argv):
    """No new key for a shipped topology (the CLI JSON of the paper's runs is unchanged)."""
    code, out, err = cli(*argv, "--topology", "paper-5dof", "--json")
    assert code == 0, err
    assert "topology_file" not in json.loads(out)
def test_labels_and_pairs_of_a_topology_file_by_path_and_by_name(tr4cyl):
    """output_labels / transmissibility_pairs resolve a user's file (they knew shipped names
    only: a file's plots lost their labels and pairs)."""
    from conftest import TR4CYL

    from activemount.topologies import generated_module, output_labels, transmissibility_pairs

    labels = output_labels(TR4CYL)
    assert labels["m1_c_z"] == "cradle side of mount 1, vertical"
    assert labels["m3_c_z"] == "m3_c_z"  # no label: its name
    assert set(labels) == set(tr4cyl.outputs)
    pairs = (("m1_p_z", "m1_c_z"), ("m2_p_z", "m2_c_z"))
    assert transmissibility_pairs(TR4CYL) == pairs
    # a result carries the name; the file loaded in this process answers to it
    assert output_labels("tr4cyl") == labels and transmissibility_pairs("tr4cyl") == pairs
    module = generated_module(TR4CYL)
    assert module.TOPOLOGY == "tr4cyl" and generated_module(module) is module
    assert output_labels("no-such-topology") == {} and transmissibility_pairs("nope") == ()
    fr = tr4cyl.frequency_response(freq=[10.0, 20.0], force=1.0)
    assert fr.topology_file["topology_file"] == TR4CYL
    import matplotlib.pyplot as plt

    tp = fr.plot(kind="transmissibility")
    plt.close(tp.figure)
