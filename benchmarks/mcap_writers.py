"""Could the Foxglove SDK write the recordings? Its MCAP writer against the ``mcap`` package.

Takes the messages of a short closed-loop run (the single cylinder, 2 s, in-process, camera
frames included: ~2700 messages, 20 MB) and writes them with both writers, zstd chunks of 4 MB
(the recorder's settings), best of 3 each. Prints both times, whether the files are the same
bytes and whether they hold the same messages (topic, log time, publish time, data).

    python benchmarks/mcap_writers.py
    ... RESULT sdk_over_mcap_write_time=<ratio>   (SDK time / mcap package time)
"""

from __future__ import annotations

import io
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

CHUNK = 4 * 1024 * 1024


def messages_of_a_run(folder: Path) -> list[tuple[str, str, bytes, int, int, bytes]]:
    """(topic, schema name, schema bytes, log time, publish time, data) of a 2 s closed loop."""
    from mcap.reader import make_reader

    from orchestrator.runs import run_scenario
    from orchestrator.scenario import load_scenario
    from orchestrator.scenario.graph import check

    scenario = load_scenario(ROOT / "scenarios" / "single_cylinder.yaml", ["stop_time=2"])
    run_scenario(check(scenario), folder, execution="in_process")
    out = []
    with open(folder / "recording.mcap", "rb") as stream:
        for schema, channel, message in make_reader(stream).iter_messages(log_time_order=False):
            out.append(
                (channel.topic, schema.name, schema.data, message.log_time,
                 message.publish_time, message.data)
            )  # fmt: skip
    return out


def with_mcap(messages) -> bytes:
    from mcap.writer import CompressionType, Writer

    stream = io.BytesIO()
    writer = Writer(stream, compression=CompressionType.ZSTD, chunk_size=CHUNK)
    writer.start(profile="", library="hector-cosim")
    schemas, channels = {}, {}
    for topic, schema, data, log_time, publish_time, payload in messages:
        if schema not in schemas:
            schemas[schema] = writer.register_schema(schema, "protobuf", data)
        if topic not in channels:
            channels[topic] = writer.register_channel(topic, "protobuf", schemas[schema])
        writer.add_message(channels[topic], log_time, payload, publish_time)
    writer.finish()
    return stream.getvalue()


def with_sdk(messages, path: Path) -> bytes:
    import foxglove
    from foxglove.mcap import MCAPCompression, MCAPWriteOptions

    context = foxglove.Context()
    options = MCAPWriteOptions(compression=MCAPCompression.Zstd, chunk_size=CHUNK, profile="")
    writer = foxglove.open_mcap(path, allow_overwrite=True, context=context, writer_options=options)
    channels = {}
    for topic, schema, data, log_time, _, payload in messages:
        if topic not in channels:
            channels[topic] = foxglove.Channel(
                topic,
                schema=foxglove.Schema(name=schema, encoding="protobuf", data=data),
                message_encoding="protobuf",
                context=context,
            )
        channels[topic].log(payload, log_time=log_time)  # no publish time in the SDK's API
    writer.close()
    return path.read_bytes()


def read_back(data: bytes) -> list[tuple[str, int, int, bytes]]:
    from mcap.reader import make_reader

    reader = make_reader(io.BytesIO(data))
    return [
        (c.topic, m.log_time, m.publish_time, m.data)
        for _, c, m in reader.iter_messages(log_time_order=False)
    ]


def best_of(function, repeats=3) -> tuple[float, bytes]:
    times, result = [], b""
    for _ in range(repeats):
        start = time.perf_counter()
        result = function()
        times.append(time.perf_counter() - start)
    return min(times), result


def main() -> None:
    with tempfile.TemporaryDirectory() as folder:
        folder = Path(folder)
        messages = messages_of_a_run(folder / "run")
        size = sum(len(m[5]) for m in messages)
        print(f"{len(messages)} messages, {size / 1e6:.1f} MB of payload")
        mcap_s, mcap_bytes = best_of(lambda: with_mcap(messages))
        sdk_s, sdk_bytes = best_of(lambda: with_sdk(messages, folder / "sdk.mcap"))
    ours, theirs = read_back(mcap_bytes), read_back(sdk_bytes)
    same_messages = ours == theirs
    same_data = [m[:2] + m[3:] for m in ours] == [m[:2] + m[3:] for m in theirs]
    print(f"mcap package: {mcap_s * 1e3:.0f} ms, {len(mcap_bytes)} bytes")
    print(f"Foxglove SDK: {sdk_s * 1e3:.0f} ms, {len(sdk_bytes)} bytes")
    print(f"same bytes: {mcap_bytes == sdk_bytes}; same messages (with publish times): "
          f"{same_messages}; same topics, log times and data: {same_data}")  # fmt: skip
    print(f"RESULT sdk_over_mcap_write_time={sdk_s / mcap_s:.2f}")


if __name__ == "__main__":
    main()
