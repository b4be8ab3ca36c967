"""The bus's flags of ``hector run`` and ``hector component``: Zenoh endpoints and config."""

from __future__ import annotations

import argparse
from pathlib import Path

from components.sdk.problems import Problem, ProblemsError

#: how long a ``--connect`` endpoint may take to answer before it counts as unreachable [s]
CONNECT_PROBE_S = 3.0


def add_zenoh_config_argument(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--zenoh-config",
        metavar="FILE",
        help="Zenoh config (JSON5) for this process and every component: TLS, user/password "
        "authentication (docs/architecture.md: Bus layout and isolation)",
    )


def check_endpoints(listen: list[str] | None, connect: list[str] | None) -> None:
    """Zenoh endpoints (``--listen``, ``--connect``) must be ``<protocol>/<address>``."""
    import zenoh

    from components.sdk.bus import session_config

    problems = []
    for option, endpoints in (("--listen", listen), ("--connect", connect)):
        for endpoint in endpoints or []:
            try:
                session_config(**{option[2:]: [endpoint]})
            except zenoh.ZError:
                problems.append(
                    Problem(
                        option,
                        f"{endpoint!r} is not a zenoh endpoint",
                        "write <protocol>/<address>, e.g. tcp/0.0.0.0:7447",
                    )
                )
    if problems:
        raise ProblemsError(problems)


def check_listen(listen: list[str] | None, zenoh_config: str | None) -> None:
    """Every ``--listen`` endpoint must be one Zenoh can listen on now (a busy port, an unknown
    protocol or an address this machine does not have is one line, exit 2)."""
    from components.sdk.bus import EndpointError, probe_listen

    try:
        probe_listen(list(listen or []), zenoh_config)
    except EndpointError as error:
        raise ProblemsError([Problem(error.flag, str(error), error.fix)]) from None


def unreachable(connect: list[str] | None, zenoh_config: str | None) -> list[str]:
    """The ``--connect`` endpoints no Zenoh peer answers on within :data:`CONNECT_PROBE_S`."""
    if not connect:
        return []
    from components.sdk.bus import unreachable as probe_connect

    return probe_connect(list(connect), CONNECT_PROBE_S, zenoh_config)


def check_zenoh_config(path: str | None) -> None:
    """A ``--zenoh-config`` file must exist and parse as a Zenoh config (one line if not)."""
    if path is None:
        return
    from components.sdk.bus import ZenohConfigError, read_zenoh_config

    if not Path(path).is_file():
        raise ProblemsError([Problem("--zenoh-config", f"no file {path}", "give a JSON5 file")])
    try:
        read_zenoh_config(path)
    except ZenohConfigError as error:
        raise ProblemsError(
            [Problem("--zenoh-config", str(error), "see the Zenoh config reference")]
        ) from None
