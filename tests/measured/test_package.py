"""activemount.measured as a package: its public API and its modules, one job each."""

import importlib
import pkgutil

import activemount.measured as measured

MODULES = sorted(m.name for m in pkgutil.iter_modules(measured.__path__))


def test_the_package_names_its_public_api():
    assert sorted(measured.__all__) == sorted(set(measured.__all__))
    for name in measured.__all__:
        obj = getattr(measured, name)
        assert obj.__module__.split(".")[:2] == ["activemount", "measured"], name
        assert obj.__doc__ and obj.__doc__.strip(), name


def test_every_module_says_its_job():
    assert MODULES == ["files", "fit", "frf", "identify", "jacobian", "measurement",
                       "mount_models", "records", "secondary", "written"]
    for name in MODULES:
        mod = importlib.import_module(f"activemount.measured.{name}")
        assert mod.__doc__ and mod.__doc__.strip().splitlines()[0], name
