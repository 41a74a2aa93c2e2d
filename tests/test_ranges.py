"""activemount.ranges: START:STOP:N[:log] with units, one value, refusals in one line."""

import numpy as np
import pytest
from conftest import _RANGE
from hypothesis import given, settings  # noqa: E402

from activemount.errors import ActivemountError
from activemount.ranges import parse_range


def test_linear_log_and_single_values():
    np.testing.assert_allclose(parse_range("1:3:3", "freq").values(), [1.0, 2.0, 3.0])
    np.testing.assert_allclose(parse_range("10:1000:3:log", "freq").values(), [10, 100, 1000])
    r = parse_range("400", "freq")
    assert (r.start, r.stop, r.n) == (400.0, 400.0, 1)
    np.testing.assert_array_equal(r.values(), [400.0])


def test_values_with_units_in_si():
    r = parse_range("1 kN/mm:2 kN/mm:2", "vary['k']", kind="stiffness")
    np.testing.assert_allclose(r.values(), [1e6, 2e6])


@pytest.mark.parametrize("text, message", [
    ("1:2", "freq: expected START:STOP:N[:log], got '1:2'"),
    ("1:2:x", "freq: N must be an integer, got 'x'"),
    ("1:2:0", "freq: N must be >= 1, got 0"),
    ("2:1:3", "freq: empty or reversed range 2:1; give START < STOP"),
    ("0:1:3:log", "freq: a log scale needs START > 0, got 0"),
    ("a:1:3", "freq: 'a' is not a number"),
    ("inf:1:3", "freq: 'inf' is not finite"),
])
def test_refusals_name_the_argument(text, message):
    with pytest.raises(ActivemountError) as err:
        parse_range(text, "freq")
    assert str(err.value).startswith(message)


def test_n_optional_where_asked():
    assert parse_range("1:2", "rpm", need_n=False).n is None


@given(_RANGE)
@settings(max_examples=300, deadline=None)
def test_parse_range_is_a_range_or_one_line_error(text):
    try:
        r = parse_range(text, "vary['k_m2z']", "stiffness")
    except ActivemountError as exc:
        assert "\n" not in str(exc) and str(exc).startswith("vary['k_m2z']: ")
        return
    assert np.isfinite(r.start) and np.isfinite(r.stop)
    assert r.n is None or r.n >= 1
    if r.n and r.n > 1:
        assert r.start < r.stop
    if r.log:
        assert r.start > 0
