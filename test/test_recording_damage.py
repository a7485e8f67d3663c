# Copyright 2026 The joint_limits_qp Authors
#
# Licensed under the Apache License, Version 2.0 (the "License");
# you may not use this file except in compliance with the License.
# You may obtain a copy of the License at
#
#     http://www.apache.org/licenses/LICENSE-2.0
#
# Unless required by applicable law or agreed to in writing, software
# distributed under the License is distributed on an "AS IS" BASIS,
# WITHOUT WARRANTIES OR CONDITIONS OF ANY KIND, either express or implied.
# See the License for the specific language governing permissions and
# limitations under the License.

"""The reader on hostile files: bounded in time and memory, and reading past the damage.

Each file is crafted by :mod:`hostile_bags`; each test asserts what was recovered, what the
report says, and (generously: the machine is shared) the time and the memory it took.
"""

import os
from pathlib import Path
import struct
import sys
import time
import tracemalloc

from joint_limits_qp.bag import BagReader, MAX_ERRORS, ReadLimits
from mcap.reader import make_reader
import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
import hostile_bags  # noqa: E402

MB = 1024 * 1024


def read(path, **kwargs):
    """``(values, reader, seconds, peak traced bytes)`` of a full read."""
    reader = BagReader(path, **kwargs)
    tracemalloc.start()
    start = time.perf_counter()
    try:
        messages = list(reader)
        seconds = time.perf_counter() - start
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    values = [int(m.message.data[0]) if m.msgtype == 'std_msgs/msg/Float64MultiArray'
              else None for m in messages]
    return values, reader, seconds, peak


@pytest.fixture(scope='module')
def commands(tmp_path_factory):
    """A finalised bag of 3000 commands (value = index) and its chunks' offsets and times."""
    path = hostile_bags.record_commands(tmp_path_factory.mktemp('commands') / 'c.mcap', 3000)
    with open(path, 'rb') as stream:
        summary = make_reader(stream).get_summary()
    chunks = [(c.chunk_start_offset, c.chunk_length, c.message_start_time, c.message_end_time)
              for c in summary.chunk_indexes]
    assert len(chunks) >= 8
    return path, chunks


def in_chunks(chunks, indexes):
    """The command values inside the chunks ``indexes`` (log time = value * 2 ms)."""
    return {v for i in indexes for v in range(3000)
            if chunks[i][2] <= v * 2_000_000 <= chunks[i][3]}


def test_a_gigabyte_of_zeros_is_skipped_at_disk_speed(tmp_path):
    path = hostile_bags.zeros(tmp_path / 'zeros.mcap', 1 << 30)
    assert hostile_bags.sparse_size(path) < MB  # the test writes nothing
    values, reader, seconds, peak = read(path)
    report = reader.report
    assert values == [] and report.truncated
    assert seconds < 2.0 and peak < 32 * MB
    assert report.bytes_unread == (1 << 30) - 8
    assert report.errors == ['zeros.mcap: byte 8: zeros: 1.1 GB up to the end of the file '
                             'hold no chunk and are skipped']


def test_zeros_on_disk_are_scanned_not_walked(commands, tmp_path):
    path, chunks = commands
    data = path.read_bytes()
    bad = tmp_path / 'zeros_then_data.mcap'
    with open(bad, 'wb') as stream:  # written zeros: no hole to skip, every block is read
        stream.write(data[:chunks[0][0]])
        for _ in range(128):
            stream.write(bytes(MB))
        stream.write(data[chunks[0][0]:])
    assert hostile_bags.sparse_size(bad) > 128 * MB
    values, reader, seconds, peak = read(bad)
    assert values == list(range(3000))
    assert seconds < 4.0 and peak < 32 * MB
    # The footer still points to the summary's old offset: the 134 MB it would now span are
    # not read as a summary.
    summary_start, = struct.unpack_from('<Q', data, len(data) - 8 - 20)
    assert reader.report.errors == [
        f'zeros_then_data.mcap: byte {summary_start}: summary of 134.2 MB is above the limit of '
        '67.1 MB (max_record_bytes); summary ignored',
        f'zeros_then_data.mcap: byte {chunks[0][0]}: zeros: 134.2 MB skipped, reading resumes '
        f'at the chunk at byte {chunks[0][0] + 128 * MB}']


def test_zeros_between_chunks_cost_only_the_chunks_they_cover(commands, tmp_path):
    path, chunks = commands
    data = bytearray(path.read_bytes())
    start, end = chunks[2][0], chunks[5][0]   # chunks 2-4 and their indexes
    data[start:end] = bytes(end - start)          # a power cut's zero-filled blocks
    bad = tmp_path / 'holes.mcap'
    bad.write_bytes(bytes(data))
    values, reader, seconds, _ = read(bad)
    lost = in_chunks(chunks, (2, 3, 4))
    assert values == [v for v in range(3000) if v not in lost]
    assert 0 < len(lost) < 3000 // 2
    assert any(f'byte {start}: zeros:' in e and 'reading resumes at the chunk at byte' in e
               for e in reader.report.errors), reader.report.errors
    assert reader.report.messages_lost == len(lost)


def test_random_garbage_is_skipped_to_the_next_chunk(commands, tmp_path):
    path, chunks = commands
    data = path.read_bytes()
    start = chunks[3][0]
    junk = np.random.default_rng(7).integers(0, 256, 16 * MB, dtype=np.uint8).tobytes()
    bad = tmp_path / 'garbage.mcap'
    bad.write_bytes(data[:start] + junk + data[start:])
    values, reader, seconds, peak = read(bad)
    assert values == list(range(3000))             # nothing was overwritten, nothing lost
    assert seconds < 10.0 and peak < 64 * MB
    assert any(f'byte {start}: no MCAP record: 16.8 MB skipped' in e
               for e in reader.report.errors), reader.report.errors


def test_a_declared_bomb_is_not_decompressed(tmp_path):
    path = hostile_bags.zstd_bomb(tmp_path / 'bomb.mcap', 1_500_000_000)
    assert path.stat().st_size < 100_000
    values, reader, seconds, peak = read(path)
    assert values == [] and seconds < 2.0 and peak < 8 * MB
    assert any('chunk unreadable (declares 1.5 GB uncompressed, above the limit of 67.1 MB '
               '(max_chunk_bytes); not decompressed)' in e for e in reader.report.errors)


@pytest.mark.parametrize('content_size', [True, False])
def test_a_chunk_inflating_past_what_it_declares_stops_at_the_declared_size(
        tmp_path, content_size):
    path = hostile_bags.zstd_bomb(tmp_path / 'bomb.mcap', 300_000_000, declared=MB,
                                  content_size=content_size)
    values, reader, seconds, peak = read(path)
    assert values == [] and seconds < 2.0 and peak < 3 * MB + MB // 2
    needle = ('its zstd frame 300000000' if content_size
              else 'inflates to more than the 1048576 bytes it declares')
    assert any(needle in e for e in reader.report.errors), reader.report.errors


def test_the_chunk_limit_is_configurable(commands):
    path, chunks = commands
    values, reader, _, _ = read(path, limits=ReadLimits(max_chunk_bytes=1024))
    assert values == []
    assert len(reader.report.errors) + reader.report.errors_unlisted == len(chunks)
    assert 'above the limit of 1.0 kB (max_chunk_bytes)' in reader.report.errors[0]


@pytest.mark.parametrize('length', [0, 1000, 1 << 40, (1 << 64) - 1])
def test_a_chunk_length_that_lies_is_read_by_its_fields(commands, tmp_path, length):
    path, chunks = commands
    bad = tmp_path / 'lying.mcap'
    bad.write_bytes(hostile_bags.set_length(path.read_bytes(), chunks[0][0], length))
    values, reader, _, _ = read(bad)
    assert values == list(range(3000))
    assert reader.report.errors == [
        f'lying.mcap: byte {chunks[0][0]}: chunk declares {length} bytes but its fields add up '
        f'to {chunks[0][1] - 9}: read by its fields']


def test_a_chunk_whose_lengths_all_lie_costs_that_chunk_only(commands, tmp_path):
    path, chunks = commands
    data = hostile_bags.set_length(path.read_bytes(), chunks[1][0], 1 << 40)
    records_at = chunks[1][0] + 9 + 28 + 4 + len('zstd')  # its records' length field
    data = data[:records_at] + struct.pack('<Q', 1 << 39) + data[records_at + 8:]
    bad = tmp_path / 'lying.mcap'
    bad.write_bytes(data)
    values, reader, _, _ = read(bad)
    lost = in_chunks(chunks, (1,))
    assert values == [v for v in range(3000) if v not in lost] and lost
    assert any(f'byte {chunks[1][0]}: chunk with damaged fields' in e
               and f'resumes at the chunk at byte {chunks[2][0]}' in e
               for e in reader.report.errors), reader.report.errors
    assert reader.report.lost_time_range_ns == (chunks[1][2], chunks[1][3])


def test_a_record_running_past_the_end_is_reported_and_skipped(commands, tmp_path):
    path, chunks = commands
    data = path.read_bytes()
    index_at = chunks[0][0] + chunks[0][1]         # the message index after the first chunk
    assert data[index_at] == 0x07
    bad = tmp_path / 'past_end.mcap'
    bad.write_bytes(hostile_bags.set_length(data, index_at, 1 << 50))
    values, reader, _, _ = read(bad)
    assert values == list(range(3000))
    assert any(f'byte {index_at}: a record (opcode 0x07) declares {1 << 50} bytes, past the '
               'end of the file (' in e
               and f' left): {chunks[1][0] - index_at} bytes skipped, ' in e
               and f'resumes at the chunk at byte {chunks[1][0]}' in e
               for e in reader.report.errors), reader.report.errors


def test_a_cut_chunk_at_the_end_is_still_a_cut(commands, tmp_path):
    path, chunks = commands
    bad = tmp_path / 'cut.mcap'
    bad.write_bytes(path.read_bytes()[:chunks[-1][0] + chunks[-1][1] // 2])
    values, reader, _, _ = read(bad)
    assert values == [v for v in range(3000) if v not in in_chunks(chunks, (len(chunks) - 1,))]
    assert reader.report.truncated
    assert reader.report.errors[-1].endswith('bytes unreadable)')
    assert 'file ends inside a record' in reader.report.errors[-1]


@pytest.mark.parametrize('chunked', [False, True])
def test_a_joint_state_with_two_million_joints_is_skipped_undecoded(tmp_path, chunked):
    path = hostile_bags.huge_joint_state(tmp_path / 'huge.mcap', 2_000_000, chunked=chunked)
    values, reader, seconds, peak = read(path)
    # Outside a chunk its 64 MB are never read; inside one, the chunk is inflated (64 MB, under
    # the 64 MiB limit) but the message is not copied out of it.
    assert values == [] and seconds < 2.0 and peak < (80 * MB if chunked else 4 * MB)
    assert reader.report.too_large == 1 and not reader.report.complete
    assert reader.report.errors == [
        'huge.mcap: /joint_states: a message at log time 1 ns is 64.0 MB, above the limit of '
        '1.0 MB for sensor_msgs/msg/JointState: skipped']
    assert '1 messages above the size limits skipped' in reader.report.describe()


@pytest.mark.parametrize('joints, kept', [(6, True), (1000, True), (5000, False)])
def test_joint_states_are_capped_at_max_joints(tmp_path, joints, kept):
    path = hostile_bags.huge_joint_state(tmp_path / 'js.mcap', joints, chunked=True)
    messages = list(BagReader(path))
    assert len(messages) == int(kept)
    if kept:
        assert len(messages[0].message.position) == joints
    else:
        reader = BagReader(path)
        list(reader)
        assert reader.report.errors == [
            'js.mcap: /joint_states: a message at log time 1 ns has 5000 joints, above the '
            'limit of 1000 (max_joints): skipped']


def test_errors_beyond_the_first_hundred_are_counted(commands, tmp_path):
    path, chunks = commands
    data = bytearray(path.read_bytes())
    many = tmp_path / 'many.mcap'
    with open(many, 'wb') as stream:
        stream.write(data[:chunks[0][0]])
        for _ in range(150):
            stream.write(data[chunks[0][0]:chunks[0][0] + chunks[0][1]])
    values, reader, _, _ = read(many, limits=ReadLimits(max_chunk_bytes=1024))
    report = reader.report
    assert len(report.errors) == MAX_ERRORS and report.errors_unlisted == 50
    assert '150 problems' in report.describe()
    assert os.path.getsize(many) > 150 * chunks[0][1]


def test_private_records_are_skipped_quietly(commands, tmp_path):
    path, chunks = commands
    data = path.read_bytes()
    private = struct.pack('<BQ', 0x81, 5) + b'hello'  # MCAP leaves 0x80-0xff to applications
    bad = tmp_path / 'private.mcap'
    bad.write_bytes(data[:chunks[1][0]] + private + data[chunks[1][0]:])
    values, reader, _, _ = read(bad)
    assert values == list(range(3000))
    # The summary moved by the inserted bytes and is ignored (its CRC); the private record
    # itself is neither an error nor unread bytes.
    assert reader.report.bytes_unread == 0
    assert all(f'byte {chunks[1][0]}:' not in e for e in reader.report.errors), \
        reader.report.errors
