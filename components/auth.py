"""The run key: only a run's own orchestrator steers its components, only they answer it.

The orchestrator makes a random 256-bit key per run and hands it to the component processes it
starts in the environment variable ``HECTOR_RUN_KEY`` (never on a command line, never on the
bus). Every life-cycle query carries, as its Zenoh attachment, a sequence number and a tag
(keyed BLAKE2b, 128 bit) over the run id, the component, the operation, the sequence number and
the payload's length; every reply carries a tag over the same fields and the reply's length.
So:

* a query from outside the run (no key) cannot be made to verify, and a recorded query cannot be
  replayed (the component accepts only sequence numbers above the last one it accepted);
* an outside queryable on a component's control key cannot answer in its place (its reply does
  not verify, the orchestrator drops it and waits for the real one).

The payload bytes themselves are not hashed: a camera frame and its distance image are ~1 MB
per step, and hashing them would cost ~1.5-3 ms of CPU per frame on each side (BLAKE2b at
350-650 MB/s here). Changing a message's bytes in flight needs a position on the path between
two processes, which an outside session on the bus does not have (it only sees copies; a copy of
a query it re-sends carries a used sequence number); against that, use Zenoh's TLS.

Not covered (use Zenoh's own TLS and user/password authentication, ``--zenoh-config``, when the
bus spans hosts): confidentiality (anyone on the bus can read the samples and the queries'
payloads: outputs are published for observers on purpose) and who may join the bus at all.
"""

from __future__ import annotations

import hashlib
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
        mac = hashlib.blake2b(key=self._key, digest_size=TAG_BYTES, person=b"hector-" + kind)
        for part in fields:  # length-prefixed: no two field lists give the same input
            mac.update(len(part).to_bytes(8, "big"))
            mac.update(part)
        return mac.digest()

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
    """What a tag covers: who, which operation, which query, and the message's length."""
    length = len(message).to_bytes(8, "big")
    return (run_id.encode(), component.encode(), op.encode(), number, length)
