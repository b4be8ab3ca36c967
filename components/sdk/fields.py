"""Reading nested YAML data as its field tables say, every problem collected (no exceptions).

One :class:`FieldReader` reads a whole file: the scenario (``orchestrator.scenario.reader``)
and its world (``components.world.reader``) both read through it, so that a field of one kind
(a number, a vector, a seed, a duration, a choice, a signal, ...) is checked by one rule with
one message wherever it is. :meth:`FieldReader.read` takes the rule from the field's
:class:`components.sdk.problems.Field` (kind, default, bounds, its own ``fix``); the methods
named after the kinds read a value that has no table entry of its own (a list item, a point
of ``keep_clear``) or whose default is not the table's (a mesh texture's: the world's). A
method returns the value read or, after reporting a problem, the value the rest of the
reading goes on with (the default, or as each method says).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

from components.sdk.problems import (
    Field,
    Problem,
    check_duration,
    check_seed,
    did_you_mean,
    number_fix,
    yaml_float_text,
)

#: :meth:`FieldReader.read`'s ``default`` when the field table's default applies
TABLE = object()


class FieldReader:
    """Collects the problems of one file (``file``) while reading it; every field path is
    prefixed with ``prefix`` (``"world."`` where the world is read on its own)."""

    def __init__(self, file: str = "", prefix: str = "", problems: list[Problem] | None = None):
        self.file = file
        self.prefix = prefix
        self.problems: list[Problem] = problems if problems is not None else []

    def problem(self, where: str, message: str, fix: str = "") -> None:
        self.problems.append(Problem(f"{self.prefix}{where}", message, fix, self.file))

    # ----------------------------------------------------------------- mappings and lists
    def section(
        self, value: Any, where: str, fix: str | None = None, nullable: bool = True
    ) -> Mapping | None:
        """A mapping of a field table: None (left out) reads as ``{}`` if ``nullable``;
        anything else that is not a mapping is a problem, and None. Without ``fix`` the
        message names the type found (fix: ``use key: value``); with it (a section's own
        example), it is ``must be a mapping`` and that fix."""
        if value is None and nullable:
            return {}
        if isinstance(value, Mapping):
            return value
        if fix is None:
            self.problem(where, f"must be a mapping, got {type(value).__name__}", "use key: value")
        else:
            self.problem(where, "must be a mapping", fix)
        return None

    def entries(self, value: Any, where: str, fix: str) -> Mapping:
        """An open mapping (parameters, counts): any empty value reads as ``{}``; anything
        else that is not a mapping is a problem, and ``{}``."""
        value = value or {}
        if not isinstance(value, Mapping):
            self.problem(where, "must be a mapping", fix)
            return {}
        return value

    def items(self, value: Any, where: str, fix: str) -> list:
        """A list: any empty value reads as ``[]``; anything else that is not a list is a
        problem, and ``[]``."""
        value = value or []
        if not isinstance(value, list):
            self.problem(where, "must be a list", fix)
            return []
        return value

    def unknown(
        self,
        data: Mapping,
        fields: Mapping[str, Field],
        path: str,
        message: str = "unknown field",
        fix: str | None = None,
    ) -> None:
        """A problem for each key of ``data`` that ``fields`` does not have; the fix lists
        the fields (sorted) unless ``fix`` says otherwise."""
        for key in data:
            if key not in fields:
                self.problem(
                    f"{path}{key}",
                    message + did_you_mean(key, fields),
                    fix or f"use one of {', '.join(sorted(fields))}",
                )

    # ----------------------------------------------------------------- a field by its table
    def read(
        self,
        data: Mapping,
        fields: Mapping[str, Field],
        key: str,
        path: str = "",
        default: Any = TABLE,
        **options: Any,
    ) -> Any:
        """``data[key]`` (``default`` when left out: the table's, unless given) read as
        ``fields[key]`` says; the field's path is ``path + key``. ``options`` go to the
        kind's method (``choices``: ``noun``; ``name``: ``fallback``)."""
        spec = fields[key]
        default = spec.default if default is TABLE else default
        where = f"{path}{key}"
        value = data.get(key, default)
        kind = spec.kind
        if kind == "number":
            if spec.exclusive_minimum not in (None, 0.0) or spec.maximum is not None:
                raise ValueError(f"{where}: bounds the reader does not check")  # a bug here
            return self.number(value, where, default, spec.minimum, spec.exclusive_minimum == 0.0)
        if kind == "integer":
            fallback = default if default is not None else 0
            return self.integer(value, where, spec.minimum, spec.maximum, fallback)
        if kind == "vector":
            return self.vector(value, where, spec.length, default)
        if kind == "seed":
            return self.seed(value, where, default)
        if kind == "boolean":
            return self.boolean(value, where, default)
        if kind == "name":
            return self.name(value, where, **options)
        if kind == "choice":
            return self.choice(value, where, spec.choices, default, spec.fix)
        if kind == "choices":
            return self.choices(value, where, spec.choices, default, spec.fix, **options)
        if kind == "duration":
            return self.duration(value, where, allow_zero=spec.minimum == 0)
        if kind == "number_or_boolean":
            return self.number_or_boolean(value, where, spec.fix)
        if kind in ("list", "signals"):
            return self.items(value, where, spec.fix)
        if kind == "counts" or (kind == "mapping" and spec.fields is None):
            return self.entries(value, where, spec.fix)
        if kind == "mapping":
            return self.section(value, where, spec.fix or None)
        raise ValueError(f"{where}: a {kind} field is read by its own code")

    # ----------------------------------------------------------------- values by kind
    def number(
        self,
        value: Any,
        where: str,
        default: float | None = None,
        minimum: float | None = None,
        positive: bool = False,
    ) -> float | None:
        """A finite number (``> 0`` if ``positive``, else ``>= minimum`` if given) as a
        float; ``default`` in place of a missing or non-finite one, the value itself after a
        bound problem."""
        if value is None:
            self.problem(where, "is required", f"give {where.rpartition('.')[2]} as a number")
            return default
        if isinstance(value, bool) or not isinstance(value, int | float):
            self.problem(
                where, f"must be a number, got {value!r}", number_fix(value, "write a plain number")
            )
            return default
        if not math.isfinite(value):
            self.problem(where, f"must be a finite number, got {value}", "e.g. 1.0")
            return default
        if positive and value <= 0:
            self.problem(where, f"must be > 0, got {value}", "use a positive value")
        elif minimum is not None and value < minimum:
            self.problem(where, f"must be >= {minimum}, got {value}", "raise it")
        return float(value)

    def integer(
        self,
        value: Any,
        where: str,
        minimum: float | None = None,
        maximum: float | None = None,
        fallback: Any = 0,
    ) -> Any:
        """An integer (never a float or a boolean) in ``minimum .. maximum``; ``fallback``
        in place of any other value."""
        if (
            isinstance(value, bool)
            or not isinstance(value, int)
            or (minimum is not None and value < minimum)
            or (maximum is not None and value > maximum)
        ):
            bounds = f"in {minimum}..{maximum}" if maximum is not None else f">= {minimum}"
            self.problem(where, f"must be an integer {bounds}, got {value!r}")
            return fallback
        return value

    def vector(self, value: Any, where: str, length: int, default: Any = None) -> tuple[float, ...]:
        """A list of ``length`` finite numbers as a tuple of floats; ``default`` (zeros if
        None) in place of any other value, which the fix's example shows."""
        shaped = isinstance(value, list | tuple) and len(value) == length
        numbers = shaped and all(  # the right shape, maybe with NaN or inf in it
            isinstance(v, int | float) and not isinstance(v, bool) for v in value
        )
        if not (numbers and all(math.isfinite(v) for v in value)):
            example = f"write e.g. {list(default) if default is not None else [0.0] * length}"
            if isinstance(value, list | tuple):
                example = next(
                    (number_fix(v, example) for v in value if yaml_float_text(v)), example
                )
            self.problem(
                where,
                f"must be a list of {length} {'finite ' if numbers else ''}numbers, got {value!r}",
                example,
            )
            return tuple(default) if default is not None else (0.0,) * length
        return tuple(float(v) for v in value)

    def seed(self, value: Any, where: str, default: int) -> int:
        """A seed (:func:`components.sdk.problems.check_seed`); ``default`` in place of any
        other value."""
        seed, message, fix = check_seed(value)
        if seed is None:
            self.problem(where, message, fix)
            return default
        return seed

    def boolean(self, value: Any, where: str, fallback: bool) -> bool:
        """true or false; ``fallback`` in place of any other value."""
        if not isinstance(value, bool):
            self.problem(where, f"must be true or false, got {value!r}")
            return fallback
        return value

    def name(self, value: Any, where: str, fallback: str) -> str:
        """A non-empty string; ``fallback`` in place of any other value."""
        if not isinstance(value, str) or not value:
            self.problem(where, f"must be a non-empty string, got {value!r}")
            return fallback
        return value

    def choice(
        self, value: Any, where: str, choices: tuple[str, ...], default: str, fix: str = ""
    ) -> str:
        """One of ``choices``; ``default`` in place of any other value."""
        if not isinstance(value, str) or value not in choices:
            self.problem(where, f"must be one of {', '.join(choices)}, got {value!r}", fix)
            return default
        return value

    def choices(
        self,
        value: Any,
        where: str,
        choices: tuple[str, ...],
        default: tuple[str, ...],
        fix: str = "",
        noun: str = "choice",
    ) -> tuple[str, ...]:
        """A list of distinct items of ``choices`` (one item alone reads as a list of it), as
        a tuple; a value that is no list of strings reads as ``default``, unknown items are
        left out, repeated ones kept once."""
        if isinstance(value, str):
            value = [value]
        if not isinstance(value, list | tuple) or not all(isinstance(v, str) for v in value):
            self.problem(where, f"must be a list of {noun} names, got {value!r}", fix)
            value = default
        unknown = [v for v in value if v not in choices]
        if unknown:
            self.problem(
                where, f"unknown {noun} {unknown[0]!r}" + did_you_mean(unknown[0], choices), fix
            )
            value = [v for v in value if v in choices]
        if len(set(value)) != len(value):
            self.problem(where, f"names a {noun} twice: {list(value)}", fix)
        return tuple(dict.fromkeys(value))

    def duration(self, value: Any, where: str, allow_zero: bool = False) -> int:
        """Seconds as integer nanoseconds (:func:`components.sdk.problems.check_duration`);
        0 in place of any other value."""
        ns, message, fix = check_duration(value, allow_zero=allow_zero)
        if ns is None:
            self.problem(where, message, fix)
            return 0
        return ns

    def number_or_boolean(self, value: Any, where: str, fix: str = "") -> Any:
        """A number or true/false (not NaN); None in place of any other value."""
        if not isinstance(value, int | float) or value != value:  # value != value: NaN
            self.problem(
                where, f"must be a number or true/false, got {value!r}", number_fix(value, fix)
            )
            return None
        return value

    def signal(self, value: Any, where: str, components: Mapping) -> tuple[str, str] | None:
        """``component.variable`` of one of ``components`` (the file's instances) as
        (component, variable); None in place of any other value. Without any components
        (reported once, where they are read) only the form is checked."""
        if not isinstance(value, str) or value.count(".") != 1:
            self.problem(where, f"must be component.variable, got {value!r}", "e.g. dyn.body_pose")
            return None
        component, variable = value.split(".")
        if not components:
            return None
        if component not in components:
            self.problem(
                where,
                f"unknown component {component!r}" + did_you_mean(component, components),
                f"use one of {', '.join(map(str, components))}",
            )
            return None
        return component, variable
