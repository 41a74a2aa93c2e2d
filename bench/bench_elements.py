"""A sweep with hysteretic mounts against the same sweep with Kelvin-Voigt mounts.

Run with ``make bench``.  powertrain-3d as shipped (Kelvin-Voigt mounts) and a copy of it
whose two active mounts are hysteretic along their z axes (k (1 + i eta), eta = 0.1; written
to a temporary file and derived once), the sweep kernel ``response_batch`` (what ``activemount
sweep --quantity response`` runs per chunk) over the same parameter sets (k_em1z varied) and
frequencies, every linear displacement output.  A Kelvin-Voigt topology solves its
frequencies in the vectorised symmetric block solver; a frequency-dependent one by the
partially pivoted elimination with the axes' k*(w) added at each frequency (no Python loop
in either).  Warm JIT cache (one small call first), best of three; one run, the ratio from
the same run; JSON in bench/results/elements.json.  Not a test.
"""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np
from _common import best, parser, write_results

from activemount.model import Model

SHIPPED = Path(__file__).resolve().parent.parent / "derivation" / "topologies" / "powertrain-3d.toml"
EDITS = (
    ('name = "powertrain-3d"', 'name = "powertrain-3d-hysteretic-bench"'),
    ('c_em1z = { kind = "damping", default = "350 N*s/m" }',
     'c_em1z = { kind = "damping", default = "350 N*s/m" }\n'
     'eta_em = { kind = "loss_factor", default = 0.1 }'),
    ('kz = "k_em1z"\ncx = "c_em1x"\ncy = "c_em1y"\ncz = "c_em1z"',
     'kz = "k_em1z"\ncx = "c_em1x"\ncy = "c_em1y"\nmodel = { z = "hysteretic" }\netaz = "eta_em"'),
    ('kz = "k_em2z"\ncx = "c_em2x"\ncy = "c_em2y"\ncz = "c_em2z"',
     'kz = "k_em2z"\ncx = "c_em2x"\ncy = "c_em2y"\nmodel = { z = "hysteretic" }\netaz = "eta_em"'),
)


def hysteretic_copy(folder: Path) -> Path:
    """powertrain-3d with hysteretic z axes on its active mounts, as a topology file."""
    text = SHIPPED.read_text()
    for old, new in EDITS:
        assert text.count(old) == 1, old
        text = text.replace(old, new)
    path = folder / "powertrain-3d-hysteretic-bench.toml"
    path.write_text(text)
    return path


def sweep_time(model: Model, sets: int, nfreq: int) -> float:
    """Best time [s] of response_batch over ``sets`` values of k_em1z x ``nfreq`` frequencies."""
    k = model.kernels
    P = np.repeat(model.params.array()[None], sets, axis=0)
    P[:, k.PARAM_NAMES.index("k_em1z")] = np.geomspace(1e5, 1e6, sets)
    omega = 2 * np.pi * np.geomspace(5.0, 500.0, nfreq)
    u = model.input_vector(10.0)
    pos = np.array([i for i, kind in enumerate(model.output_kinds) if kind == "displacement"],
                   np.int64)
    out = [np.empty((sets, nfreq, pos.size)) for _ in range(3)]
    k.response_batch(omega[:8], P[:2], u, pos, *(o[:2, :8] for o in out))  # compile / load
    return best(lambda: k.response_batch(omega, P, u, pos, *out))


def main() -> None:
    args = parser(__doc__, "elements", sets=200, nfreq=2000).parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        kv = Model("powertrain-3d")
        hyst = Model(str(hysteretic_copy(Path(tmp))))
        t_kv = sweep_time(kv, args.sets, args.nfreq)
        t_h = sweep_time(hyst, args.sets, args.nfreq)
    points = args.sets * args.nfreq
    doc = {"sets": args.sets, "frequencies": args.nfreq, "points": points,
           "kelvin_voigt_s": t_kv, "hysteretic_s": t_h, "ratio": t_h / t_kv,
           "target_ratio": 1.5}
    print(f"sweep {args.sets} sets x {args.nfreq} frequencies ({points:,} points), "
          f"powertrain-3d: Kelvin-Voigt {t_kv:.3f} s, hysteretic active mounts {t_h:.3f} s, "
          f"ratio {t_h / t_kv:.2f} (target <= 1.5)")
    write_results(args.out, doc)


if __name__ == "__main__":
    main()
