"""The ``static`` command: static deflection under gravity and constant input loads."""

from __future__ import annotations

from ..model.loads import constant_inputs
from ..model.static import GRAVITY_DIRECTIONS, StaticLoads, static_analysis
from .common import add_command, load_model, model_args, printed_json


def add_parsers(sub) -> None:
    p = add_command(sub, "static", cmd_static)
    model_args(p)
    p.add_argument("--gravity", action="store_true",
                   help="add every body's weight (g = 9.80665 m/s^2 along --gravity-direction)")
    p.add_argument("--gravity-direction", dest="direction", default=None,
                   choices=tuple(GRAVITY_DIRECTIONS),
                   help="direction of gravity in topology axes (default: the topology file's "
                        "gravity key, else -z: z up)")
    p.add_argument("--drive", dest="drives", metavar="NAME=VALUE", action="append", default=[],
                   help="a constant input: NAME=VALUE in N or N*m, e.g. --drive T_eng='150 N*m'; "
                        "repeatable")


def cmd_static(args) -> int:
    """static deflection under gravity and constant loads (K u = f)

    The static deflection of every body (K u = f), every element's deflection (b relative
    to a, its own axes) and force on its b side, and the outputs that have a static value,
    under the bodies' weight (--gravity) and constant inputs (--drive NAME=VALUE, e.g. an
    engine torque).  A body no element holds is a one-line error naming the DOF."""
    model = load_model(args)
    drives = constant_inputs(model, args.drives)
    result = static_analysis(model, StaticLoads(gravity=args.gravity, direction=args.direction,
                                                drives=drives))
    if printed_json(args, result.to_dict()):
        return 0
    print(result.table())
    return 0


COMMANDS = {"static": cmd_static}
