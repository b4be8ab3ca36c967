"""Fixtures of the orchestrator tests: a real FMI 2.0 co-simulation FMU built with pythonfmu."""

import subprocess
import sys

import pytest

SCALER = """
from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real


class Scaler(Fmi2Slave):
    description = "y = k * u and the time integral of u"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.k = 2.0
        self.u = 0.0
        self.y = 0.0
        self.total = 0.0
        self.register_variable(Real("k", causality=Fmi2Causality.parameter, variability=Fmi2Variability.tunable))
        self.register_variable(Real("u", causality=Fmi2Causality.input))
        self.register_variable(Real("y", causality=Fmi2Causality.output))
        self.register_variable(Real("total", causality=Fmi2Causality.output))

    def do_step(self, current_time, step_size):
        self.y = self.k * self.u
        self.total += self.u * step_size
        return True
"""


@pytest.fixture(scope="module")
def scaler_fmu(tmp_path_factory):
    folder = tmp_path_factory.mktemp("fmu")
    (folder / "Scaler.py").write_text(SCALER)
    subprocess.run(
        [sys.executable, "-m", "pythonfmu", "build", "-f", "Scaler.py", "-d", str(folder)],
        cwd=folder,
        check=True,
        capture_output=True,
        timeout=120,
    )
    return folder / "Scaler.fmu"
