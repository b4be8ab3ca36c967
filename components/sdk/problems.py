"""User-facing validation problems: where (file, field), what is wrong, and how to fix it."""

from __future__ import annotations

import difflib
import math
import os
import re
import traceback
from collections.abc import Iterable
from dataclasses import dataclass
from decimal import Decimal
from typing import Any


@dataclass(frozen=True)
class Problem:
    """One problem found in user input, printed as a single line."""

    field: str
    message: str
    fix: str = ""
    file: str = ""

    def line(self) -> str:
        where = f"{self.file}: " if self.file else ""
        fix = f" (fix: {self.fix})" if self.fix else ""
        return f"{where}{self.field}: {self.message}{fix}"


class ProblemsError(ValueError):
    """Raised with every problem found at once; ``str()`` is one line per problem."""

    def __init__(self, problems: list[Problem]):
        self.problems = list(problems)
        super().__init__("\n".join(p.line() for p in self.problems))


def did_you_mean(name: object, choices: Iterable[str]) -> str:
    """`` (did you mean 'gain'?)`` for the name of ``choices`` closest to ``name`` (a typo:
    difflib's ratio 0.6 or more), else ""; for the end of an "unknown ..." message."""
    close = difflib.get_close_matches(str(name), [str(c) for c in choices], n=1, cutoff=0.6)
    return f" (did you mean {close[0]!r}?)" if close else ""


# --------------------------------------------------------------------------- value checks
#: Simulated time is integer nanoseconds in an int64 (the wire's ``t_ns``, ``period_ns``...).
INT64_MAX = 2**63 - 1
#: Seeds: any integer 0 .. 2**63 - 1 (an int64 on the wire, numpy's ``default_rng`` takes it).
SEED_MAX = 2**63 - 1
_FLOAT_TEXT = re.compile(r"^([-+]?)(\d*)(?:\.(\d*))?(?:[eE]([-+]?)(\d+))?$")


def yaml_float_text(value: Any) -> str | None:
    """How to write ``value`` (a string that reads as a float to Python but as a string to
    YAML 1.1, e.g. ``1e300``) so that YAML reads a float (``1.0e+300``); None if it is not one."""
    if not isinstance(value, str):
        return None
    match = _FLOAT_TEXT.match(value.strip())
    if not match or not (match.group(2) or match.group(3)):
        return None
    sign, whole, fraction, exp_sign, exponent = match.groups()
    text = f"{sign}{whole or '0'}.{fraction or '0'}"
    if exponent is not None:
        text += f"e{exp_sign or '+'}{exponent}"
    return text


def number_fix(value: Any, fix: str) -> str:
    """The fix for a value that is not a number: for ``'1e300'`` say that YAML needs a dot."""
    text = yaml_float_text(value)
    if text is not None:
        return f"a float needs a dot and a signed exponent in YAML: write {text}"
    return fix


def check_duration(value: Any, allow_zero: bool = False) -> tuple[int | None, str, str]:
    """``value`` [s] as integer nanoseconds: ``(ns, "", "")``, or ``(None, message, fix)``.

    A duration must be a finite number of seconds that is a whole number of nanoseconds, > 0
    (>= 0 with ``allow_zero``) and at most int64 nanoseconds (about 292 years); it is never
    rounded (``1e-12`` is an error, not 0).
    """
    if isinstance(value, bool) or not isinstance(value, int | float):
        return None, f"must be a number of seconds, got {value!r}", number_fix(value, "e.g. 0.01")
    if not math.isfinite(value):
        return None, f"must be a finite number of seconds, got {value}", "e.g. 0.01"
    lowest = ">= 0" if allow_zero else "> 0"
    if value < 0 or (value == 0 and not allow_zero):
        return None, f"must be {lowest} s, got {value}", "e.g. 0.01"
    exact = Decimal(value if isinstance(value, int) else repr(value)) * 10**9
    if exact != exact.to_integral_value():
        ns = int(exact.to_integral_value())
        if ns == 0 and not allow_zero:
            return None, f"{value} s is below 1 ns (it would round to 0)", "use at least 1e-09 s"
        return (
            None,
            f"{value} s is not a whole number of nanoseconds",
            f"round it to whole ns, e.g. {_seconds_text(ns)}",
        )
    ns = int(exact)
    if ns > INT64_MAX:
        return (
            None,
            f"{value} s does not fit in int64 nanoseconds (at most {INT64_MAX / 1e9:.4g} s)",
            "use a smaller value",
        )
    return ns, "", ""


def _seconds_text(ns: int) -> str:
    return f"{Decimal(ns) / 10**9:f}".rstrip("0").rstrip(".") or "0"


def check_seed(value: Any) -> tuple[int | None, str, str]:
    """A seed: an integer 0 .. 2**63 - 1 (:data:`SEED_MAX`); ``(seed, "", "")`` or
    ``(None, message, fix)``."""
    fix = "e.g. 0; any integer from 0 to 2**63 - 1"
    if isinstance(value, bool) or not isinstance(value, int):
        text = yaml_float_text(value)
        if isinstance(value, float) and value.is_integer() and 0 <= value <= SEED_MAX:
            fix = f"write it without a dot: {int(value)}"
        elif text is not None and float(text).is_integer() and 0 <= float(text) <= SEED_MAX:
            fix = f"write it as a whole number: {int(float(text))}"
        return None, f"must be an integer from 0 to 2**63 - 1, got {value!r}", fix
    if not 0 <= value <= SEED_MAX:
        return None, f"must be an integer from 0 to 2**63 - 1, got {value}", fix
    return value, "", ""


def one_line(error: BaseException | str, limit: int = 300) -> str:
    """An exception's message on one line (a multi-line message is joined with ``; ``)."""
    text = str(error) or type(error).__name__
    text = "; ".join(part.strip(" -") for part in text.splitlines() if part.strip())
    return text if len(text) <= limit else text[: limit - 3] + "..."


def error_line(error: BaseException) -> str:
    """A block's exception as the host reports it: its type, message and the file and line it
    was raised at, on one line (``ValueError: bad input (component.py:42)``)."""
    frame = traceback.extract_tb(error.__traceback__)[-1] if error.__traceback__ else None
    where = f" ({os.path.basename(frame.filename)}:{frame.lineno})" if frame else ""
    return f"{type(error).__name__}: {error}{where}".replace("\n", " ")


# --------------------------------------------------------------------------- field tables
#: What a :class:`Field` holds (``kind``); ``orchestrator.scenario.schema`` maps each to JSON
#: Schema.
FIELD_KINDS = (
    "any",  # any value (read with str(), e.g. a description or a name)
    "name",  # a non-empty string
    "string",  # a string (matching ``pattern``)
    "boolean",  # true or false
    "number",  # a finite number (minimum / exclusive_minimum / maximum apply)
    "integer",  # an integer (minimum / maximum apply), never a float or a boolean
    "seed",  # an integer 0 .. 2**63 - 1 (check_seed)
    "duration",  # seconds, > 0 (>= 0 with minimum=0), whole ns, int64 ns (check_duration)
    "number_or_boolean",  # a number or true/false (not NaN)
    "choice",  # one of ``choices``
    "choices",  # a list of distinct items of ``choices``
    "vector",  # a list of ``length`` finite numbers
    "vectors",  # a list of such lists
    "signal",  # "component.output"
    "signals",  # a list of them
    "counts",  # a mapping "component.output" -> integer >= 1
    "mapping",  # a mapping of the ``fields`` table
    "list",  # a list of mappings of the ``fields`` table
    "instances",  # a mapping of instance name -> mapping of the ``fields`` table
)


@dataclass(frozen=True)
class Field:
    """One field of a mapping in a scenario: what the validator accepts there (``kind`` and its
    bounds), its default, unit and meaning. The readers take their field names, defaults and
    rules from these tables (``orchestrator.scenario.reader``, ``components.world.reader``,
    both through :class:`components.sdk.fields.FieldReader`); ``orchestrator.scenario.schema``
    writes the same tables as a JSON Schema, so the two cannot disagree about a field's name."""

    kind: str
    description: str
    default: Any = None  # None: no default (required, or derived as the description says)
    unit: str = ""
    required: bool = False
    nullable: bool = False  # null (and for a list or mapping: any empty value) reads as absent
    minimum: float | None = None
    exclusive_minimum: float | None = None
    maximum: float | None = None
    length: int | None = None  # of a vector
    pattern: str | None = None  # a string's regular expression (re.search, as JSON Schema does)
    choices: tuple[str, ...] = ()
    fields: Any = None  # dict[str, Field] of a mapping, list or instances
    fix: str = ""  # the fix of a wrong value where the kind's rule has none of its own (a
    # choice's meaning, a list's or a section's example): components.sdk.fields

    def __post_init__(self) -> None:
        if self.kind not in FIELD_KINDS:
            raise ValueError(f"field kind {self.kind!r} is not one of {FIELD_KINDS}")


class SalvageWarning(UserWarning):
    """A recording without its end (a killed run, a full disk) was read up to its last
    complete chunk; the message says how much that is (``orchestrator.recording.mcap_file``)."""


def writable_folder(folder, field: str = "--out"):
    """``folder`` made (with its parents) if need be and checked writable; returned as a
    Path. A file in its place, a folder that cannot be made or written: one
    :class:`ProblemsError` naming ``field`` (``--out`` in the CLI, ``out`` in the API)."""
    from pathlib import Path

    path = Path(folder)
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        reason = error.strerror or str(error)
        if path.exists() and not path.is_dir():
            reason = "it is a file, not a directory"
        raise ProblemsError(
            [Problem(field, f"cannot create the directory {folder}: {reason}", "name a directory")]
        ) from None
    if not os.access(path, os.W_OK | os.X_OK):
        raise ProblemsError(
            [Problem(field, f"the directory {folder} is not writable", "name a writable directory")]
        )
    return path
