"""Shared by the tests of activemount.adaptive: the paper's sine and the attenuation in dB."""

import math

from activemount.timedomain import signals

SINE = signals.sine(10.0, 400.0, -math.pi / 2)  # Eq. 40: 10 sin(2 pi 400 t)


def _att_db(r, j=0):
    b, a = r.rms()
    return 20 * math.log10(b[j] / a[j])
