"""The run key: only a run's own orchestrator steers its components, only they answer it.

The orchestrator makes a random 256-bit key per run and hands it to the component processes it
starts in the environment variable ``HECTOR_RUN_KEY`` (never on a command line, never on the
bus). Every life-cycle query carries, as its Zenoh attachment, a sequence number and a tag
(HMAC-SHA256 truncated to 128 bit) over the run id, the component, the operation, the sequence
number and the payload; every reply carries a tag over the same fields and the reply's bytes.
So:

* a query from outside the run (no key) cannot be made to verify, and a recorded query cannot be
  replayed (the component accepts only sequence numbers above the last one it accepted);
* an outside queryable on a component's control key cannot answer in its place (its reply does
  not verify, the orchestrator drops it and waits for the real one).

Cost: HMAC-SHA256 runs at ~1.5 GB/s here (OpenSSL, SHA extensions), so a camera frame and its
distance image (~1 MB per renderer step) cost ~0.7 ms on each side.

Not covered (use Zenoh's own TLS and user/password authentication, ``--zenoh-config``, when the
bus spans hosts): confidentiality (anyone on the bus can read the samples and the queries'
payloads: outputs are published for observers on purpose) and who may join the bus at all.
"""

from __future__ import annotations

import hmac
import os
import secrets
from collections.abc import Mapping

ENV_VAR = "HECTOR_RUN_KEY"
KEY_BYTES = 32
TAG_BYTES = 16
SEQUENCE_BYTES = 8


class RunKeyError(ValueError):
    """The run key in the environment is missing or malformed."""


class RunKey:
    """A run's secret key: signs and verifies life-cycle queries and their replies."""

    __slots__ = ("_key",)

    def __init__(self, key: bytes):
        if len(key) != KEY_BYTES:
            raise RunKeyError(f"a run key has {KEY_BYTES} bytes, got {len(key)}")
        self._key = bytes(key)

    @classmethod
    def new(cls) -> RunKey:
        return cls(secrets.token_bytes(KEY_BYTES))

    @classmethod
    def from_environment(cls, environ: Mapping[str, str] = os.environ) -> RunKey:
        text = environ.get(ENV_VAR)
        if not text:
            raise RunKeyError(
                f"{ENV_VAR} is not set: a lockstep component is started by its orchestrator "
                "(hector run), which hands it the run's key"
            )
        try:
            return cls(bytes.fromhex(text))
        except ValueError as error:
            raise RunKeyError(f"{ENV_VAR} is not a {KEY_BYTES}-byte hex key ({error})") from None

    def environment(self) -> dict[str, str]:
        """The environment entry that hands this key to a child process."""
        return {ENV_VAR: self._key.hex()}

    def _tag(self, kind: bytes, fields: tuple[bytes, ...]) -> bytes:
        mac = hmac.new(self._key, b"hector-" + kind, "sha256")
        for part in fields:  # length-prefixed: no two field lists give the same input
            mac.update(len(part).to_bytes(8, "big"))
            mac.update(part)
        return mac.digest()[:TAG_BYTES]

    def sign_query(
        self, run_id: str, component: str, op: str, sequence: int, payload: bytes
    ) -> bytes:
        """The attachment of a query: the sequence number (8 bytes, big endian) and its tag."""
        number = sequence.to_bytes(SEQUENCE_BYTES, "big")
        return number + self._tag(b"query", _fields(run_id, component, op, number, payload))

    def verify_query(
        self, run_id: str, component: str, op: str, attachment: bytes | None, payload: bytes
    ) -> int | None:
        """The query's sequence number if its attachment verifies, else None."""
        if attachment is None or len(attachment) != SEQUENCE_BYTES + TAG_BYTES:
            return None
        number, tag = attachment[:SEQUENCE_BYTES], attachment[SEQUENCE_BYTES:]
        fields = _fields(run_id, component, op, number, payload)
        if not hmac.compare_digest(tag, self._tag(b"query", fields)):
            return None
        return int.from_bytes(number, "big")

    def sign_reply(
        self, run_id: str, component: str, op: str, sequence: int, reply: bytes
    ) -> bytes:
        """The attachment of the reply to query ``sequence``: a tag over it and the reply."""
        number = sequence.to_bytes(SEQUENCE_BYTES, "big")
        return self._tag(b"reply", _fields(run_id, component, op, number, reply))

    def verify_reply(
        self,
        run_id: str,
        component: str,
        op: str,
        sequence: int,
        reply: bytes,
        attachment: bytes | None,
    ) -> bool:
        if attachment is None or len(attachment) != TAG_BYTES:
            return False
        return hmac.compare_digest(
            attachment, self.sign_reply(run_id, component, op, sequence, reply)
        )


def _fields(run_id: str, component: str, op: str, number: bytes, message: bytes) -> tuple:
    """What a tag covers: who, which operation, which query, and the message."""
    return (run_id.encode(), component.encode(), op.encode(), number, message)
