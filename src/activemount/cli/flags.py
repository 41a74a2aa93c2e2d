"""The one table from API argument names to command-line flags.

Library errors and warnings speak in API terms: a message starts with the argument it is
about (``"freq_hz: must be finite and > 0 Hz, got -1"``) and names other arguments in
backticks (``"make `duration` at least 6 s"``).  When ``activemount`` prints one, it maps the
leading name and every backticked name through :data:`FLAGS` (and the command's entry of
:data:`COMMAND_FLAGS`, which wins) with :func:`to_flags`; names not in the table print as they
are.  A new flag that receives a library argument gets its line here, and nowhere else.
"""

from __future__ import annotations

from ..errors import LEADING_ARG, QUOTED_ARG

#: API argument -> flag, for every command.
FLAGS = {
    # the model (model_args)
    "topology": "--topology",
    "model": "--topology",
    "parameter_file": "--params",
    "overrides": "--set",
    # the harmonic excitation (excitation_args)
    "freq": "--freq",
    "freq_hz": "--freq",
    "carrier_hz": "--freq",
    "force": "--force",
    "loads": "--drive",
    "targets": "--targets",
    # controls
    "actuator": "--actuator",
    "actuators": "--actuator",
    "control": "--control",
    "positions": "--positions",
    "weights": "--weights",
    "authority_vertical": "--authority",
    "force_limit": "--force-limit",
    # time-domain runs (run_args)
    "duration": "--duration",
    "fs": "--fs",
    "window": "--window",
    "switch_on": "--switch-on",
    "seed": "--seed",
    "hold": "--hold",
    "signal_spec": "--signal",
    "signal": "--signal",
    "phase": "--phase",
    # adaptive algorithms (nlms, runup)
    "algorithm": "--algorithm",
    "step_size": "--mu",
    "step_size_normalized": "--mu-normalized",
    "length": "--length",
    "leakage": "--leakage",
    "offset": "--offset",
    "frequencies_hz": "--ref-freqs",
    "secondary_path_gain": "--sp-gain",
    "secondary_path_phase_deg": "--sp-phase-deg",
    "error_sensor": "--error-sensor",
    "snr_db": "--snr-db",
    "taps": "--taps",
    "update": "--update",
    "regularization": "--regularization",
    "actuator_limits": "--actuator-limit",
    "saturation": "--saturation",
    "saturation_leak": "--saturation-leak",
    # frequency-response functions and export
    "input": "--input",
    "outputs": "--outputs",
    "quantity": "--quantity",
    "reference": "--reference",
    "element": "--element",
    "format": "--format",
    # datasets read back (plot, fit --measured)
    "no_verify": "--no-verify",
    # engine orders
    "rpm": "--rpm",
    "orders": "--orders",
    "amplitudes": "--order-amplitudes",
    "force_law": "--force-law",
    "ref_rpm": "--ref-rpm",
}

#: Per command: where one API name means another flag there (None: print the name as is).
COMMAND_FLAGS = {
    "static": {"drives": "--drive", "direction": "--gravity-direction", "topology": "--topology"},
    "frf": {"path": "--out", "db": "--db"},
    "export": {"path": "--out"},
    "simulate": {"path": "--out", "target": "--control"},
    "runup": {"path": "--rpm-file", "start": "--rpm", "stop": "--rpm", "force": None},
    "sweep": {"vary": "--vary", "sample": "--sample", "count": "--count", "out": "--out",
              "overwrite": "--overwrite", "table": "--table", "dtype": "--dtype",
              "complex_as": "--complex", "workers": "--workers", "force_workers": "--force-workers",
              "scheduler": "--scheduler", "chunk_points": "--chunk-points"},
    "plot": {"path": "--out", "var": "--var", "x": "--x", "select": "--select", "db": "--db"},
    "fit": {"vary": "--vary", "bounds": "--bounds", "loss_scale": "--loss-scale",
            "loss": "--loss", "starts": "--starts", "measurements": "--measured",
            "path": "--measured", "mapping": "--mapping", "channels": "--channels",
            "nperseg": "--nperseg", "band": "--band"},
    "identify-mount": {"path": None, "mass": "--mass", "nperseg": "--nperseg",
                       "band": "--band", "coherence_min": "--coherence-min"},
    "design": {"vary": "--vary", "bounds": "--bounds", "objective": "--objective",
               "objectives": "--objective", "constraint": "--constraint",
               "constraints": "--constraint", "starts": "--starts", "method": "--method",
               "bound_factor": "--bound-factor", "max_iterations": "--max-iterations",
               "population": "--population"},
    "nlms": {"out": "--out", "band": "--band", "secondary_path": "--secondary-path",
             "sources": "--secondary-path", "aux_noise": "--aux-noise",
             "sp_length": "--sp-length", "sp_mu": "--sp-mu", "sp_warmup": "--sp-warmup"},
}


#: API call a library message points to -> the command that shows the same (``to_flags``).
API_COMMANDS = {
    "`Model.params.names`": "`activemount info`",
    "`Model.params`": "`activemount info`",
    "`Model.modes()`": "`activemount info`",
    "`Model.frequency_response`": "`activemount response`",
    "`run_sweep`, same arguments": "the same `activemount sweep` command",
    "`run_sweep`": "`activemount sweep --out`",
}


def flag(name: str, command: str | None = None) -> str:
    """The flag of API argument ``name`` (in ``command``), or ``name`` itself."""
    return _table(command).get(name) or name


def to_flags(message: str, command: str | None = None) -> str:
    """``message`` with its leading argument name(s) and backticked names as flags.

    ``"weights['P1']: must be >= 0"`` (one entry of an argument) reads
    ``"--weights: 'P1' must be >= 0"``.  API calls it points to read as the commands that
    show the same (:data:`API_COMMANDS`).
    """
    table = _table(command)
    for api, command_text in API_COMMANDS.items():
        message = message.replace(api, command_text)
    m = LEADING_ARG.match(message)
    if m:
        names = m.group(1).split("/")
        if all(table.get(n) for n in names):
            key = f" {m.group(2)[1:-1]}" if m.group(2) else ""
            message = "/".join(table[n] for n in names) + ":" + key + message[m.end():]
    return QUOTED_ARG.sub(lambda q: table.get(q.group(1)) or q.group(0), message)


def _table(command: str | None) -> dict:
    return {**FLAGS, **COMMAND_FLAGS.get(command, {})}
