"""The software environment a run records, and the pinned versions the set-up installs."""

import platform
from importlib import metadata
from pathlib import Path

from packaging.requirements import Requirement
from packaging.utils import canonicalize_name

from orchestrator.environment import NUMERICAL_PACKAGES, package_version, software_environment

ROOT = Path(__file__).resolve().parents[2]


def pinned_versions() -> dict[str, str]:
    """constraints.txt as {canonical distribution name: version}."""
    pins = {}
    for line in (ROOT / "constraints.txt").read_text().splitlines():
        line = line.split("#", 1)[0].strip()
        if line:
            name, version = line.split("==")
            pins[canonicalize_name(name)] = version.strip()
    return pins


def test_the_environment_names_python_the_platform_and_each_numerical_package():
    environment = software_environment()
    assert environment["python"] == platform.python_version()
    assert environment["platform"] == platform.platform()
    assert list(environment)[2:] == list(NUMERICAL_PACKAGES)
    for name in NUMERICAL_PACKAGES:
        assert environment[name] == metadata.version(name)
    assert package_version("no-such-distribution-hector") == "not installed"


def test_constraints_pin_every_numerical_package_and_the_set_up_installed_them():
    pins = pinned_versions()
    assert set(NUMERICAL_PACKAGES) <= set(pins)
    for name in NUMERICAL_PACKAGES:  # scripts/setup.sh installs with -c constraints.txt
        assert package_version(name) == pins[name], (name, package_version(name), pins[name])
    dependencies = {
        canonicalize_name(Requirement(text).name) for text in metadata.requires("hector-cosim")
    }
    assert dependencies <= set(pins)  # every direct dependency, the dev extra's too
