"""Hong, Moon & Kim, *Bidirectional Multi-Spectral Vibration Control …*, Actuators 2024, 13, 171.

The 2-D source-path-receiver structure, x to the right, z up::

                 W (excitation, lever arm d)
                 |
     P2  +-------v-----------------+  P1        source (engine): m_1, I_1
     P3->|   .  CG1                |            eps_1z, theta_1y
         +-----+-------------------+
   mount 2     |                   |
   k_m2z,x,zx [~]--[m_ac1]<-f_ac1  [~] mount 1: k_m1z, c_m1z (its actuator failed)
   mount 3     |  eps_ac1z,x       |
         +-----+-------------------+
     P5  |         CG2             |  P4        receiver (subframe): m_2, I_2
         +--[~]----------------[~]-+            eps_2z, theta_2y
           k_b2z              k_b1z
          ////////////////////////////  ground

P1/P2: source at the vertical / horizontal mount; P3: horizontal trend of P2 (Eq. 15);
P4/P5_vert: receiver at the vertical / horizontal path; P5_horiz: Eq. 17.

Modules:

- :mod:`.cases` — the paper's Cases 1-4 (Section 3.1): the force of Eq. 32 zeroing one
  target, before/after RMS of every position.
- :mod:`.failure` — beyond the paper: healthy (``both-active``) against damaged vertical
  actuator, by least squares.
- :mod:`.reproduce` — Sections 3.1-3.2 on Table 1 and the report ``reproduction.md``.
- ``table1.toml`` (Table 1 with units), ``tables.toml`` (Tables 2-9, for comparison only).
"""

from __future__ import annotations

import tomllib
from importlib import resources

from ...extensions import register_command, register_note, register_run_default

#: The 6-DOF model of Eq. 5-7 (with Table 1 it has a zero-stiffness mode, so it is
#: reported in the frequency domain only).
SIX_DOF_TOPOLOGY = "paper"
#: The 5-coordinate model Sections 2.3 and 3 compute with (the time-domain results).
TIME_DOMAIN_TOPOLOGY = "paper-5dof"
#: The healthy reference of the failure analysis and its vertical actuator (across mount 1).
HEALTHY_TOPOLOGY = "both-active"
VERTICAL_ACTUATOR = "f_ac2"
#: The topologies of the study (derivation/topologies/).
TOPOLOGIES = (SIX_DOF_TOPOLOGY, TIME_DOMAIN_TOPOLOGY, HEALTHY_TOPOLOGY)
#: Reference components of the multi-component controllers (Eq. 42-44) for AM and FM [Hz].
REFERENCE_COMPONENTS_HZ = (380.0, 400.0, 420.0)
#: Of a sine run in the cosine phase: the paper's runs (Eq. 40) use the sine.
SINE_PHASE_NOTE = ("the report's Table 6 drives the paper's sine (Eq. 40, `phase` sine): the "
                   "same steady state before control, another start-up transient, so another "
                   "convergence time and attenuation reached by the end of the run")
#: The paper's excitation frequency (Eq. 40-45) [Hz]: the commands' default on its topologies.
EXCITATION_HZ = 400.0
#: The parameter table (Table 1 with units) of the study's topologies.
TABLE1_FILE = "table1.toml"


def _read_toml(name: str) -> dict:
    return tomllib.loads(resources.files(__name__).joinpath(name).read_text("utf-8"))


def table1() -> dict:
    """Table 1 of the paper as raw values with units (``name -> str``)."""
    return _read_toml(TABLE1_FILE)


def paper_tables() -> dict:
    """Tables 2-9 of the paper (transcribed for comparison; nothing is fitted to them)."""
    return _read_toml("tables.toml")


register_note(TOPOLOGIES, "sine_phase", SINE_PHASE_NOTE)
register_run_default(TOPOLOGIES, "freq_hz", EXCITATION_HZ)
for _name, _summary in (
        ("cases", "the paper's Cases 1-4: control force zeroing one position"),
        ("failure", "healthy vs damaged vertical actuator (least squares)"),
        ("reproduce", "the paper's Sections 3.1-3.2 on Table 1: tables, figures")):
    register_command(_name, f"{__name__}.cli", _summary)
