"""activemount.studies.hong2024: the study's files are package data, and the paper's topology
files default to its Table 1."""

import activemount as am
from activemount.params import to_si
from activemount.studies import hong2024
from activemount.studies.hong2024.cases import CASES


def test_study_files_are_package_data():
    raw = hong2024.table1()
    assert raw["k_m1z"] == "5.46 kN/mm" and len(raw) == 32
    tables = hong2024.paper_tables()
    assert tables["positions"] == list(am.Model(hong2024.TIME_DOMAIN_TOPOLOGY).outputs)
    assert [tables[f"case{c}"]["target"] for c in CASES] == list(CASES.values())


def test_the_paper_topologies_default_to_table1():
    """The paper's topology files declare Table 1 as their defaults (the study's table1.toml
    is the transcription they were written from)."""
    raw = hong2024.table1()
    for topology in hong2024.TOPOLOGIES:
        p = am.Model(topology).params
        for name, kind in p.kinds.items():
            if name in raw:
                assert p[name] == to_si(raw[name], kind, name), (topology, name)
