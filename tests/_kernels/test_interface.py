"""activemount._kernels.interface: a general kernel not bound to a topology refuses to run."""

from __future__ import annotations

import numpy as np
import pytest


def test_unbound_kernel_refuses_to_run():
    from activemount._kernels import frequency
    from activemount._kernels.interface import UnboundKernelError

    with pytest.raises(UnboundKernelError):
        frequency.dof_response_numeric(1.0, np.zeros(3), np.zeros(1), np.zeros(1))
