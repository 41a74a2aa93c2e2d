"""activemount.extensions: the hook a study registers its notes and commands with."""

import subprocess
import sys

import pytest

from activemount import extensions
from activemount.errors import ActivemountError
from activemount.studies import hong2024 as study  # registers the paper's 400 Hz


@pytest.fixture
def clean(monkeypatch):
    monkeypatch.setattr(extensions, "_COMMANDS", dict(extensions._COMMANDS))
    monkeypatch.setattr(extensions, "_NOTES", dict(extensions._NOTES))


def test_notes_are_per_topology_and_kind(clean):
    extensions.register_note(("a", "b"), "sine_phase", "a note")
    assert extensions.note("a", "sine_phase") == extensions.note("b", "sine_phase") == "a note"
    assert extensions.note("c", "sine_phase") is None
    assert extensions.note("a", "other") is None


def test_a_command_name_is_taken_once(clean):
    c = extensions.register_command("x-cmd", "some.module", "does x")
    assert c in extensions.commands()
    assert extensions.register_command("x-cmd", "some.module", "does x") == c  # idempotent
    with pytest.raises(ActivemountError, match="^name: command 'x-cmd' is registered by "
                                               "some.module already"):
        extensions.register_command("x-cmd", "other.module", "does y")


def test_the_study_registers_its_commands_and_note_on_import():
    """Importing activemount.studies registers the paper study's commands (the CLI shows
    them) and its note; the runtime alone registers nothing (it never imports a study)."""
    code = ("import activemount.extensions as e, activemount, sys\n"
            "before = [c.name for c in e.commands()]\n"
            "import activemount.studies\n"
            "print(before, [c.name for c in e.commands()], e.note('paper-5dof', 'sine_phase')"
            " is not None, 'activemount.studies.hong2024.cli' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout.strip()
    assert out == "[] ['cases', 'failure', 'reproduce'] True False"


def test_run_defaults_are_per_topology_and_the_studys(monkeypatch):
    monkeypatch.setattr(extensions, "_RUN_DEFAULTS", dict(extensions._RUN_DEFAULTS))
    extensions.register_run_default(("a",), "freq_hz", 123.0)
    assert extensions.run_default("a", "freq_hz") == 123.0
    assert extensions.run_default("b", "freq_hz") is None
    for t in study.TOPOLOGIES:
        assert extensions.run_default(t, "freq_hz") == study.EXCITATION_HZ == 400.0
    assert extensions.run_default("powertrain-3d", "freq_hz") is None
