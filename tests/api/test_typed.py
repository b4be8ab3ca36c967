"""The API is typed and documented: ``py.typed`` ships with the package, every public function
has its parameters and return annotated, and every public function, class, method, property
and dataclass field of the API has a docstring (a field: its ``#:`` comment)."""

from __future__ import annotations

import dataclasses
import inspect
from pathlib import Path

import hector

API_CLASSES = (hector.RunResult, hector.SweepResult, hector.Signal, hector.Trajectory)
API_FUNCTIONS = (hector.run, hector.sweep, hector.load_run, hector.load_sweep, hector.validate,
                 hector.load_scenario)  # fmt: skip


def test_the_package_says_it_is_typed():
    assert (Path(hector.__file__).parent / "py.typed").is_file()


def test_every_api_function_is_annotated_and_documented():
    for function in API_FUNCTIONS:
        signature = inspect.signature(function)
        unannotated = [n for n, p in signature.parameters.items() if p.annotation is p.empty]
        assert not unannotated, (function.__name__, unannotated)
        assert signature.return_annotation is not signature.empty, function.__name__
        assert len(inspect.getdoc(function) or "") > 80, function.__name__
        # every keyword is explained in the docstring (the first argument: its subject)
        keywords = list(signature.parameters)[1:]
        missing = [n for n in keywords if f"``{n}" not in function.__doc__]
        assert not missing, (function.__name__, missing)


def test_every_public_member_of_the_result_classes_is_documented():
    for cls in API_CLASSES:
        assert inspect.getdoc(cls), cls.__name__
        for name, member in vars(cls).items():
            if name.startswith("_") or not (callable(member) or isinstance(member, property)):
                continue
            assert inspect.getdoc(member), f"{cls.__name__}.{name}"
        source = inspect.getsource(cls)
        for field in dataclasses.fields(cls):
            if field.name.startswith("_"):
                continue
            line = next(
                line for line in source.splitlines() if line.strip().startswith(f"{field.name}:")
            )
            assert "#:" in line, f"{cls.__name__}.{field.name} has no #: comment"
