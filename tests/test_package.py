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
