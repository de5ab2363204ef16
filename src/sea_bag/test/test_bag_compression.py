"""zstd chunk compression: smaller bags, same data, read by the index reader."""

from __future__ import annotations

import shutil

import numpy as np
import pytest
from rosbags.rosbag2 import Reader

from sea_bag import BagError, BagRecorder, storage_readers
from sea_bag.mcap_index import McapFile
from sea_bag.reader import read_bag
from sea_msgs_py import contract as c

TICKS = 20_000
TOPICS = (c.TOPIC_SPRING_WRENCH, c.TOPIC_JOINT_STATES, c.TOPIC_PRESSURE_A,
          c.TOPIC_MOTOR_COMMAND, c.TOPIC_EXPERIMENT_EVENT)


def _record(path, storage: str) -> None:
    """A 20 s, 1 kHz run: smooth signals with sensor noise, a joint-set change, late messages."""
    rng = np.random.default_rng(7)
    k = np.arange(TICKS)
    torque = 20.0 * np.sin(2 * np.pi * 1.5 * k / 1000) + rng.normal(0, 0.05, TICKS)
    angle = 0.3 * np.sin(2 * np.pi * 1.5 * k / 1000 - 0.4) + rng.normal(0, 1e-4, TICKS)
    with BagRecorder(path, storage=storage, start_ns=0, metadata={'experiment': 'zstd'}) as rec:
        for i in range(TICKS):
            s = i * 1_000_000
            rec.write_wrench(c.TOPIC_SPRING_WRENCH, s, torque_z=torque[i], frame_id=c.FRAME_SPRING)
            names = c.JOINT_NAMES if i < TICKS // 2 else c.JOINT_NAMES[:2]
            rec.write_joint_state(c.TOPIC_JOINT_STATES, s, names, angle[i] * np.arange(1, 4)
                                  [:len(names)], velocity=(0.1,) * len(names))
            rec.write_fluid_pressure(c.TOPIC_PRESSURE_A, s, 2e5 + 1e3 * torque[i])
            if i % 7 == 3:  # late by 3 periods: out of bag-time order in the file
                rec.write_joint_state(c.TOPIC_MOTOR_COMMAND, s - 3_000_000, (c.JOINT_MOTOR,),
                                      effort=(torque[i] / 20,))
            if i % 1000 == 0:
                rec.segment(s, 'x' * (i // 1000), tick=i)  # events of growing length


@pytest.fixture(scope='module')
def bags(tmp_path_factory):
    root = tmp_path_factory.mktemp('zstd')
    for storage in ('mcap', 'mcap_uncompressed'):
        _record(root / storage, storage)
    return root / 'mcap', root / 'mcap_uncompressed'


def _size(path) -> int:
    return sum(p.stat().st_size for p in path.iterdir())


def test_default_mcap_has_zstd_chunks_and_is_several_times_smaller(bags):
    zstd, plain = bags
    with McapFile(zstd / 'mcap.mcap') as mcap:
        assert {x.compression for x in mcap.chunks} == {'zstd'} and len(mcap.chunks) > 5
    with McapFile(plain / 'mcap_uncompressed.mcap') as mcap:
        assert {x.compression for x in mcap.chunks} == {''}
    assert _size(zstd) < _size(plain) / 2.5
    info = (zstd / 'metadata.yaml').read_text()
    assert 'ros_distro: jazzy' in info and "compression_mode: ''" in info
    with Reader(zstd) as reader:  # the stock reader reads it
        assert reader.message_count == read_bag(zstd).message_count


def test_compressed_bag_reads_the_same_through_the_index_reader(bags):
    zstd, plain = bags
    a, b = read_bag(zstd), read_bag(plain)
    assert isinstance(a._reader, storage_readers.McapStorage) and a._reader.compressed
    assert a.events == b.events and a.metadata['experiment'] == 'zstd'
    series_a, series_b = a.series_many(), b.series_many()
    for topic in TOPICS:
        x, y = series_a[topic], series_b[topic]
        np.testing.assert_array_equal(x.log_ns, y.log_ns)
        np.testing.assert_array_equal(x.stamp_ns, y.stamp_ns)
        assert x.fields.keys() == y.fields.keys() and x.texts == y.texts, topic
        for key in x.fields:
            np.testing.assert_array_equal(x.fields[key], y.fields[key])
    command = series_a[c.TOPIC_MOTOR_COMMAND]
    assert (np.diff(command.log_ns) > 0).all()  # late messages sorted into place
    joints = series_a[c.TOPIC_JOINT_STATES]
    assert np.isnan(joints['position.output'][TICKS // 2:]).all()
    assert not np.isnan(joints['position.output'][:TICKS // 2]).any()
    reference = read_bag(zstd, fast=False).series(c.TOPIC_SPRING_WRENCH)
    np.testing.assert_array_equal(series_a[c.TOPIC_SPRING_WRENCH].torque_z, reference.torque_z)


def test_topics_of_a_compressed_bag_are_read_together_within_the_budget(bags, monkeypatch):
    zstd, _ = bags
    storage = read_bag(zstd)._reader
    assert storage.batches(list(TOPICS)) == [list(TOPICS)]  # 20 s: one pass
    whole = read_bag(zstd).series_many()
    monkeypatch.setattr(storage_readers, 'RAW_BATCH_BYTES', 1)
    assert storage.batches(list(TOPICS)) == [[t] for t in TOPICS]
    split = read_bag(zstd).series_many()
    for topic in TOPICS:
        np.testing.assert_array_equal(split[topic].log_ns, whole[topic].log_ns)
    plain = read_bag(bags[1])._reader
    assert plain.batches(list(TOPICS)) == [[t] for t in TOPICS]  # index points at records


def test_damaged_compressed_chunk_is_a_clear_error(bags, tmp_path):
    copy = tmp_path / 'bag'
    shutil.copytree(bags[0], copy)
    storage = copy / 'mcap.mcap'
    with McapFile(storage) as mcap:
        chunk = mcap.chunks[3]
    data = bytearray(storage.read_bytes())
    middle = chunk.chunk_offset + chunk.chunk_length // 2
    data[middle:middle + 2000] = bytes(2000)
    storage.write_bytes(bytes(data))
    with pytest.raises(BagError) as err:
        read_bag(copy).series_many()
    text = str(err.value)
    assert '\n' not in text and 'truncated or corrupt mcap file' in text
    # Depending on where the zeroed bytes fall, zstd rejects the frame itself or decodes
    # it to garbage that only the chunk CRC catches: either way the chunk is named.
    assert 'chunk at byte' in text, text
    assert 'checksum mismatch' in text or 'cannot decompress' in text, text
