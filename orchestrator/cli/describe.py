"""``hector describe``: one block's ports and parameters, with units, defaults and ranges.

A block is named as a scenario names it: a registered type (``vision``), ``module:Class``
(a block of one's own) or an FMU file (``model.fmu``). Its description is the class's own
(:meth:`~components.sdk.protocol.Component.describe` for the default parameters); a
parameter's range is what its :meth:`~components.sdk.protocol.Component.check_parameters`
refuses (probed with values far below and above the default) and its choices are
``PARAMETER_CHOICES``.
"""

from __future__ import annotations

import re
from pathlib import Path

from components.sdk.problems import Problem, ProblemsError, did_you_mean, one_line

#: values tried on a numeric scalar parameter to read its range off check_parameters
_PROBES = (-1e12, -1.0, 0.0, 1e12)


def add_parser(subparsers) -> None:
    parser = subparsers.add_parser(
        "describe",
        help="list a block's ports and parameters (units, defaults, ranges)",
        description="List a block's parameters, inputs and outputs with their types, units, "
        "defaults (start values), ranges and descriptions, as a scenario's components: and "
        "--set see them. BLOCK is a registered type (vision), module:Class (your own block; "
        "run from the folder that holds the module with PYTHONPATH=.) or an FMU file.",
    )
    parser.add_argument("block", metavar="BLOCK", help="vision, my_blocks:Doubler or model.fmu")
    parser.set_defaults(func=cmd_describe)


def cmd_describe(args) -> int:
    print(describe_text(args.block))
    return 0


def load_block(target: str):
    """The block's class and the parameters its description is asked for; a block that cannot
    be loaded is one line (:class:`ProblemsError`), the fix in the caller's terms."""
    from components.sdk.runner import load_class
    from orchestrator.scenario import BUILTIN_COMPONENTS
    from orchestrator.scenario.registry import import_fix, listing

    parameters: dict = {}
    if target.endswith(".fmu"):
        if not Path(target).is_file():
            raise ProblemsError([Problem("BLOCK", f"no FMU file {target}", "check the path")])
        spec, parameters = "components.fmu.component:FmuComponent", {"fmu": str(Path(target))}
    elif ":" in target:
        spec = target
    elif target in BUILTIN_COMPONENTS:
        spec = BUILTIN_COMPONENTS[target]
    else:
        message = f"unknown block {target!r}" + did_you_mean(target, BUILTIN_COMPONENTS)
        raise ProblemsError(
            [Problem("BLOCK", message, f"a registered type ({listing()}), module:Class or an FMU")]
        )
    try:
        return load_class(spec), parameters
    except ModuleNotFoundError as error:
        raise ProblemsError([Problem("BLOCK", str(error), import_fix(spec))]) from None
    except (AttributeError, TypeError, ValueError) as error:
        raise ProblemsError([Problem("BLOCK", one_line(error), "give module:Class")]) from None


def describe_text(target: str) -> str:
    """The block's description as text: a head line, then its parameters, inputs and
    outputs, one line each."""
    component_class, parameters = load_block(target)
    try:
        description = component_class.describe(parameters)
    except Exception as error:  # noqa: BLE001 - a user's describe may raise anything
        raise ProblemsError(
            [Problem("BLOCK", f"cannot describe it: {one_line(error)}", "check its describe()")]
        ) from None
    period = description.period_ns / 1e9
    head = (
        f"{target} ({component_class.__module__}:{component_class.__qualname__}): "
        f"{description.name}, period {period:g} s, feedthrough {description.feedthrough}"
    )
    doc = (component_class.__doc__ or "").strip().splitlines()
    lines = [head] + ([doc[0]] if doc else [])
    for causality, title in (
        ("parameter", "parameters"),
        ("input", "inputs"),
        ("output", "outputs"),
    ):
        variables = [v for v in description.variables if v.causality.value == causality]
        lines.append(f"\n{title} ({len(variables)}):")
        for v in variables:
            extra = _range(component_class, v, parameters) if causality == "parameter" else ""
            start = "none" if v.start is None else _short(v.start)
            word = "default" if causality == "parameter" else "start"
            unit = "" if v.unit in ("", "1") else f" [{v.unit}]"
            lines.append(f"  {v.name}: {v.type_signature()}{unit}, {word} {start}{extra}")
            if v.description:
                lines.append(f"      {v.description}")
    return "\n".join(lines)


def _short(value) -> str:
    text = repr(value.tolist() if hasattr(value, "tolist") else value)
    return text if len(text) <= 60 else text[:57] + "..."


def _rule(message: str, value) -> str:
    """A refusal in words without the probed value: ``gain must be >= 0``."""
    text = message
    for written in {repr(value), str(value)}:
        text = re.sub(rf"(?<![\w.]){re.escape(written)}(?![\w.])", "VALUE", text)
    text = re.sub(r",? got VALUE$", "", text)
    return text.replace(" = VALUE", "").replace("VALUE", "the value")


def _range(component_class, variable, parameters: dict) -> str:
    """``, one of a, b`` or ``, refused: <check_parameters' words>`` for the probes it
    refuses; "" where nothing is known."""
    choices = getattr(component_class, "PARAMETER_CHOICES", {}).get(variable.name)
    if choices:
        return ", one of " + ", ".join(map(str, choices))
    if variable.shape != () or variable.dtype not in ("float64", "int64", "int32"):
        return ""
    from components.sdk.protocol import resolve_parameters

    refused = []
    for probe in _PROBES:
        value = int(probe) if variable.dtype != "float64" else probe
        try:
            given = {**parameters, variable.name: value}
            values = resolve_parameters(component_class.describe(parameters), given)
            rejected = component_class.check_parameters(values)
        except Exception:  # noqa: BLE001 - a probe the class cannot take says nothing
            continue
        for message in rejected:
            rule = _rule(message, value)
            if variable.name in message and rule not in refused:
                refused.append(rule)
    if not refused and variable.dtype == "float64" and not variable.nonfinite:
        return ", finite"
    return (", range: " + "; ".join(refused)) if refused else ""
