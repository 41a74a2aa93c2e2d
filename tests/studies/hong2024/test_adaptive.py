"""activemount.studies.hong2024.adaptive: the paper's adaptive algorithms by name, their
references the paper's tones."""

import pytest

from activemount.adaptive import ALGORITHMS
from activemount.errors import ActivemountError
from activemount.studies.hong2024 import REFERENCE_COMPONENTS_HZ
from activemount.studies.hong2024.adaptive import adaptive_algorithm
from activemount.timedomain import signals


@pytest.mark.parametrize("name", list(ALGORITHMS))
def test_each_registered_name_is_its_class_with_the_parameters_given(name):
    alg = adaptive_algorithm(name, step_size=0.25, length=3)
    assert type(alg) is ALGORITHMS[name] and alg.name == name
    assert alg.step_size == 0.25 and alg.length == 3
    assert adaptive_algorithm(name) == ALGORITHMS[name]()  # the class's defaults


def test_the_multi_component_references_of_am_and_fm_are_the_papers_tones():
    """Eq. 41 (AM) and the first sidebands of Eq. 45 (FM) at 400 Hz: 380, 400 and 420 Hz."""
    assert REFERENCE_COMPONENTS_HZ == (380.0, 400.0, 420.0)
    for name in ("multi-nlms", "multi-fxlms"):
        alg = adaptive_algorithm(name)
        assert alg.reference_frequencies(signals.am(carrier_hz=400.0)) == REFERENCE_COMPONENTS_HZ
        assert alg.reference_frequencies(signals.fm(carrier_hz=400.0)) == REFERENCE_COMPONENTS_HZ
    assert adaptive_algorithm("nlms").reference_frequencies(signals.am(carrier_hz=400.0)) == (400.0,)


def test_unknown_names_and_parameters_are_one_line_errors():
    with pytest.raises(ActivemountError, match=r"^algorithm: 'rls' .*did you mean 'lms'"):
        adaptive_algorithm("rls")
    with pytest.raises(ActivemountError, match="^step_size:"):
        adaptive_algorithm("nlms", step_size=-1.0)
    with pytest.raises(TypeError):
        adaptive_algorithm("lms", secondary_path_gain=2.0)  # an FxLMS parameter
