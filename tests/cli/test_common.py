"""activemount.cli.common: the output guard, nothing non-finite printed or written."""

import math

import pytest

from activemount.cli import NON_FINITE
from activemount.cli.common import finite_doc
from activemount.errors import ActivemountError


def test_the_output_guard():
    for text in ("0.1 (inf x W)", "nan", "-inf dB", "Infinity", "[NaN]", "x = +inf;"):
        assert NON_FINITE.search(text), text
    for text in ("info", "infinite", "nano", "Nanjing", "1.5e+10", "—", "information"):
        assert not NON_FINITE.search(text), text
    assert finite_doc({"a": [1.0, {"b": 2}], "c": None}) == {"a": [1.0, {"b": 2}], "c": None}
    with pytest.raises(ActivemountError, match=r"^result.a\[1\].b is inf"):
        finite_doc({"a": [1.0, {"b": math.inf}]})
