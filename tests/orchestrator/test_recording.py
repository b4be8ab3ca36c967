"""The MCAP recorder's chunk compression: each recorder's own zstd level, and nothing changed for
other writers of MCAP in the same process."""

import threading

import mcap.writer
import numpy as np
import pytest
import zstandard
from mcap.writer import CompressionType, Writer

from components.sdk.protocol import Causality, ComponentDescription, Variable
from components.sdk.samples import Sample
from orchestrator.recording.mcap_file import ZSTD_LEVEL, Recorder, read_messages

MS = 1_000_000
#: a float32 field like the renderer's distance image: compressible, but not trivially
FIELD = Variable("field", Causality.OUTPUT, dtype="float32", shape=(256, 256), unit="m")
DESCRIPTION = ComponentDescription("c", (FIELD,), 10 * MS)


def fields(count: int) -> list[np.ndarray]:
    rng = np.random.default_rng(3)
    x = np.linspace(0.0, 6.0, 256, dtype=np.float32)
    return [
        (np.sin(x[:, None] + 0.1 * i) * np.cos(x[None, :]) + 3.0).astype(np.float32)
        + rng.normal(0.0, 0.01, (256, 256)).astype(np.float32)
        for i in range(count)
    ]


def record(path, level: int | None, arrays) -> None:
    options = {} if level is None else {"zstd_level": level}
    recorder = Recorder(path, {"c": DESCRIPTION}, **options)
    for i, array in enumerate(arrays):
        recorder.write("c", "field", Sample(FIELD, i * 10 * MS, array=array), i * 10 * MS, i)
    recorder.close()


@pytest.mark.parametrize("level", [None, 9])
def test_every_chunk_is_compressed_at_the_recorders_level(
    tmp_path, level, chunks_of, assert_compressed_at
):
    arrays = fields(24)  # 6.3 MB: a full 4 MB chunk (compressed as it fills) and the last one
    path = tmp_path / "r.mcap"  # (compressed when the file is finished)
    record(path, level, arrays)
    assert len(chunks_of(path)) >= 2
    assert_compressed_at(path, ZSTD_LEVEL if level is None else level)
    messages = list(read_messages(path))
    assert [stamp for _, _, stamp, _ in messages] == [i * 10 * MS for i in range(24)]
    expected = [Sample(FIELD, i * 10 * MS, array=a).payload() for i, a in enumerate(arrays)]
    assert [payload for *_, payload in messages] == expected


def test_the_levels_give_other_chunks_but_the_same_messages(tmp_path, chunks_of):
    arrays = fields(6)
    record(tmp_path / "fast.mcap", 1, arrays)
    record(tmp_path / "small.mcap", 19, arrays)
    fast, small = chunks_of(tmp_path / "fast.mcap"), chunks_of(tmp_path / "small.mcap")
    assert sum(len(c.data) for c in small) < sum(len(c.data) for c in fast)
    assert list(read_messages(tmp_path / "fast.mcap")) == list(
        read_messages(tmp_path / "small.mcap")
    )


def test_other_mcap_writers_keep_zstds_default_level(tmp_path, assert_compressed_at):
    data = b"".join(a.tobytes() for a in fields(2))
    # on this thread, and on a thread of its own, while a recorder's writer thread is alive
    recorder = Recorder(tmp_path / "r.mcap", {"c": DESCRIPTION}, zstd_level=19)
    got = []
    thread = threading.Thread(target=lambda: got.append(mcap.writer.zstandard.compress(data)))
    thread.start()
    thread.join()
    assert mcap.writer.zstandard.compress(data) == got[0] == zstandard.compress(data)
    assert mcap.writer.zstandard.compress(data, 1) == zstandard.compress(data, 1)
    # a plain mcap Writer here writes zstd's level-3 chunks, as it does without the recorder
    path = tmp_path / "plain.mcap"
    with open(path, "wb") as stream:
        writer = Writer(stream, compression=CompressionType.ZSTD)
        writer.start()
        channel = writer.register_channel("/x", "raw", 0)
        writer.add_message(channel, log_time=0, data=data, publish_time=0)
        writer.finish()
    recorder.close()
    assert_compressed_at(path, 3)


@pytest.mark.parametrize("level", [0, 20, True, 2.0, "1"])
def test_a_level_out_of_range_is_refused(tmp_path, level):
    with pytest.raises(ValueError, match="zstd level must be an integer from 1 to 19"):
        Recorder(tmp_path / "r.mcap", {"c": DESCRIPTION}, zstd_level=level)
