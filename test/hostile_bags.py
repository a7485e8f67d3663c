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

"""Hostile MCAP files for the reader's tests: zeros, a decompression bomb, lying lengths.

Every file is built from records the mcap library writes (or from a real recording), so
what is hostile is only what each builder says it changes.
"""

import io
import os
from pathlib import Path
import struct

from joint_limits_qp.bag import McapRecorder
from joint_limits_qp.bag.msg_definitions import full_text
from mcap.data_stream import RecordBuilder
from mcap.records import Chunk, Header
import numpy as np
import zstandard

MAGIC = b'\x89MCAP0\r\n'


def _header_bytes() -> bytes:
    builder = RecordBuilder()
    Header(profile='ros2', library='hostile').write(builder)
    return builder.end()


def _chunk_bytes(chunk: Chunk) -> bytes:
    builder = RecordBuilder()
    chunk.write(builder)
    return builder.end()


def zeros(path: Path, size: int) -> Path:
    """The MCAP magic, then zeros up to ``size`` bytes (sparse: nothing is written)."""
    with open(path, 'wb') as stream:
        stream.write(MAGIC)
        stream.truncate(size)
    return path


def record_commands(path: Path, count: int, **recorder_args) -> Path:
    """A finalised bag of ``count`` commands whose first value is their index."""
    with McapRecorder(path, **recorder_args) as bag:
        for k in range(count):
            bag.write_command(k * 0.002, [float(k), 0.0, 0.0, 0.0, 0.0, 0.0])
    return path


def chunk_offsets(data: bytes):
    """``(offset, length)`` of every chunk record in a well-framed file."""
    found, at = [], len(MAGIC)
    while at + 9 <= len(data):
        opcode, length = struct.unpack_from('<BQ', data, at)
        if opcode == 0x06:
            found.append((at, 9 + length))
        if opcode == 0x0F:
            break
        at += 9 + length
    return found


def zstd_bomb(path: Path, inflated: int, declared: int = None,
              content_size: bool = True) -> Path:
    """A header and one zstd chunk of ``inflated`` zero bytes declaring ``declared`` bytes.

    The zeros are compressed in pieces, so building the file takes no memory;
    ``content_size=False`` leaves the size out of the zstd frame.
    """
    out = io.BytesIO()
    compressor = zstandard.ZstdCompressor(level=3, write_content_size=content_size)
    with compressor.stream_writer(out, size=inflated, closefd=False) as writer:
        piece = bytes(1 << 20)
        left = inflated
        while left:
            writer.write(piece[:min(left, len(piece))])
            left -= min(left, len(piece))
    chunk = Chunk(message_start_time=0, message_end_time=0,
                  uncompressed_size=inflated if declared is None else declared,
                  uncompressed_crc=0, compression='zstd', data=out.getvalue())
    path.write_bytes(MAGIC + _header_bytes() + _chunk_bytes(chunk))
    return path


def huge_joint_state(path: Path, joints: int, chunked: bool = False) -> Path:
    """One sensor_msgs/msg/JointState of ``joints`` joints (names '', zeros)."""
    from mcap.writer import Writer

    name = b'\x01\x00\x00\x00\x00\x00\x00\x00'  # '' : length 1 with the NUL, padded to 4
    body = bytearray(b'\x00\x01\x00\x00')       # CDR little endian
    body += struct.pack('<II', 1, 2)            # stamp
    body += struct.pack('<I', 1) + b'\x00' + b'\x00' * 3  # frame_id ''
    body += struct.pack('<I', joints) + name * joints
    for _ in range(3):
        while (len(body) - 4) % 4:
            body += b'\x00'
        body += struct.pack('<I', joints)
        while (len(body) - 4) % 8:
            body += b'\x00'
        body += np.zeros(joints).tobytes()
    with open(path, 'wb') as stream:
        writer = Writer(stream, use_chunking=chunked)
        writer.start(profile='ros2', library='hostile')
        schema = writer.register_schema('sensor_msgs/msg/JointState', 'ros2msg',
                                        full_text('sensor_msgs/msg/JointState').encode())
        channel = writer.register_channel('/joint_states', 'cdr', schema)
        writer.add_message(channel, log_time=1, data=bytes(body), publish_time=1)
        writer.finish()
    return path


def set_length(data: bytes, offset: int, length: int) -> bytes:
    """``data`` with the record at ``offset`` declaring ``length`` bytes."""
    return data[:offset + 1] + struct.pack('<Q', length) + data[offset + 9:]


def sparse_size(path: Path) -> int:
    """Bytes the file really occupies on disk."""
    return os.stat(path).st_blocks * 512
