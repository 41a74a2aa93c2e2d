"""activemount: ``import activemount`` and a response load no matplotlib, xarray or pandas."""

import subprocess
import sys


# --- lazy imports -------------------------------------------------------------------------------
def test_import_and_response_do_not_load_matplotlib_or_xarray():
    code = (
        "import sys\n"
        "import activemount as am\n"
        "m = am.Model('paper-5dof')\n"
        "fr = m.frequency_response(freq=[400.0], force=10.0)\n"
        "fr.to_dict(); m.to_dict()\n"
        "from activemount.cli import main\n"
        "assert main(['response', '--json']) == 0\n"
        "assert main(['cases', '--json']) == 0\n"
        "bad = sorted(k for k in sys.modules if k.split('.')[0] in "
        "('matplotlib', 'xarray', 'pandas'))\n"
        "print('LOADED', bad)\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert "LOADED []" in proc.stdout, proc.stdout.splitlines()[-1]


def test_import_loads_no_numba_until_a_name_is_used():
    """``import activemount`` names its public API lazily (PEP 562): numpy and numba load when
    ``Model`` is first used, a subpackage when first named; an unknown name is refused."""
    code = ("import sys\n"
            "import activemount as am\n"
            "print('NUMBA', 'numba' in sys.modules, 'numpy' in sys.modules)\n"
            "assert am.Model.__name__ == 'Model' and 'Model' in dir(am)\n"
            "assert am.sweep.modal.METHODS and am.__version__\n"
            "print('NUMBA', 'numba' in sys.modules)\n"
            "try:\n    am.no_such_name\nexcept AttributeError as exc:\n    print('REFUSED', exc)\n")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=300)
    assert proc.returncode == 0, proc.stderr
    lines = proc.stdout.splitlines()
    assert lines[0] == "NUMBA False False" and lines[1] == "NUMBA True"
    assert lines[2] == "REFUSED module 'activemount' has no attribute 'no_such_name'"
