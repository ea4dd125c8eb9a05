"""Validate one MCAP file record by record and find its chunks (for BagReader)."""

import dataclasses
import io
import os
import struct
import zlib

from mcap.data_stream import ReadDataStream
from mcap.records import Channel, Header, Schema, Statistics

from quad_sim.bag.errors import BagError

try:
    import zstandard
except ImportError:  # pragma: no cover - zstandard is a dependency of the package
    zstandard = None

try:
    import lz4.frame as lz4_frame
except ImportError:  # pragma: no cover - lz4 is optional
    lz4_frame = None

MCAP_MAGIC = b'\x89MCAP0\r\n'

# MCAP record opcodes.
_OP_HEADER = 0x01
_OP_FOOTER = 0x02
_OP_SCHEMA = 0x03
_OP_CHANNEL = 0x04
_OP_MESSAGE = 0x05
_OP_CHUNK = 0x06
_OP_DATA_END = 0x0F
_OP_STATISTICS = 0x0B
_OP_NAMES = {
    0x01: 'Header', 0x02: 'Footer', 0x03: 'Schema', 0x04: 'Channel', 0x05: 'Message',
    0x06: 'Chunk', 0x07: 'MessageIndex', 0x08: 'ChunkIndex', 0x09: 'Attachment',
    0x0A: 'AttachmentIndex', 0x0B: 'Statistics', 0x0C: 'Metadata', 0x0D: 'MetadataIndex',
    0x0E: 'SummaryOffset', 0x0F: 'DataEnd',
}
_REC_HEAD = struct.Struct('<BQ')
_MSG_HEAD = struct.Struct('<HIQQ')
_CHUNK_HEAD = struct.Struct('<QQQII')


class _Malformed(Exception):
    """Bytes inside one record do not parse (internal; becomes a damage report)."""


class _StrictBytes(io.BytesIO):
    """BytesIO whose read(n) raises _Malformed instead of returning fewer bytes."""

    def read(self, size=-1):
        """Read exactly size bytes.

        :param size: number of bytes (negative: the rest)
        """
        data = super().read(size)
        if size is not None and size >= 0 and len(data) != size:
            raise _Malformed(f'field of {size} bytes runs past the end of its record')
        return data


def _parse(cls, body):
    """Parse a record body with mcap's record class, strictly.

    :param cls: mcap.records class with a static read(stream)
    :param body: the record body bytes
    """
    try:
        return cls.read(ReadDataStream(_StrictBytes(body)))
    except _Malformed:
        raise
    except Exception as exc:  # noqa: B902 - struct/unicode errors mean a malformed record
        raise _Malformed(f'malformed {cls.__name__} record: {exc}') from None


def _decompress_chunk(body):
    """Return (start, end, uncompressed bytes) of a Chunk record body, CRC-checked.

    :param body: the Chunk record body
    """
    if len(body) < _CHUNK_HEAD.size:
        raise _Malformed('Chunk record too short')
    _, _, usize, crc, clen = _CHUNK_HEAD.unpack_from(body, 0)
    offset = _CHUNK_HEAD.size
    if offset + clen + 8 > len(body):
        raise _Malformed('Chunk compression field runs past the record')
    try:
        compression = body[offset:offset + clen].decode()
    except UnicodeDecodeError:
        raise _Malformed('Chunk compression name is not UTF-8') from None
    offset += clen
    (dlen,) = struct.unpack_from('<Q', body, offset)
    offset += 8
    if offset + dlen > len(body):
        raise _Malformed('Chunk data runs past the record')
    data = body[offset:offset + dlen]
    try:
        if compression == 'zstd':
            if zstandard is None:
                raise _Malformed('zstd chunk but the zstandard package is missing')
            raw = zstandard.ZstdDecompressor().decompress(data, max_output_size=usize)
        elif compression == 'lz4':
            if lz4_frame is None:
                raise _Malformed('lz4 chunk but the lz4 package is missing')
            raw = lz4_frame.decompress(data)
        elif compression == '':
            raw = data
        else:
            raise _Malformed(f'unsupported chunk compression {compression!r}')
    except _Malformed:
        raise
    except Exception as exc:  # noqa: B902 - any decompressor error means corrupted data
        raise _Malformed(f'chunk does not decompress ({compression}): {exc}') from None
    if len(raw) != usize:
        raise _Malformed(f'chunk holds {len(raw)} bytes, its header says {usize}')
    if crc and zlib.crc32(raw) != crc:
        raise _Malformed('chunk CRC mismatch')
    return raw


def _walk_chunk(raw, schemas, channels, register, want=None, with_data=False):
    """Parse the records of an uncompressed chunk.

    :param raw: uncompressed chunk bytes
    :param schemas: schema dict to fill (register=True) or to check against
    :param channels: channel dict to fill (register=True) or to check against
    :param register: parse and register Schema and Channel records
    :param want: set of channel ids to return (None: all)
    :param with_data: return (log_time, channel, data) instead of (log_time, channel)
    """
    out = []
    append = out.append
    unpack_rec = _REC_HEAD.unpack_from
    unpack_msg = _MSG_HEAD.unpack_from
    offset = 0
    size = len(raw)
    while offset < size:
        if offset + 9 > size:
            raise _Malformed('record header runs past the end of the chunk')
        opcode, length = unpack_rec(raw, offset)
        start = offset + 9
        end = start + length
        if end > size:
            raise _Malformed(f'{_OP_NAMES.get(opcode, "record")} runs past the end of the chunk')
        if opcode == _OP_MESSAGE:
            if length < 22:
                raise _Malformed('Message record too short')
            channel_id, _, log_time, _ = unpack_msg(raw, start)
            if channel_id not in channels:
                raise _Malformed(f'message for unknown channel id {channel_id}')
            if want is None or channel_id in want:
                append((log_time, channel_id, raw[start + 22:end]) if with_data
                       else (log_time, channel_id))
        elif opcode == _OP_SCHEMA:
            if register:
                _register_schema(schemas, _parse(Schema, raw[start:end]))
        elif opcode == _OP_CHANNEL:
            if register:
                _register_channel(schemas, channels, _parse(Channel, raw[start:end]))
        elif opcode not in _OP_NAMES and opcode < 0x80:
            raise _Malformed(f'invalid record opcode 0x{opcode:02x} inside a chunk')
        offset = end
    return out


def _register_schema(schemas, schema):
    if schema.id == 0:
        raise _Malformed('Schema record with id 0')
    known = schemas.get(schema.id)
    if known is not None and (known.name, known.data) != (schema.name, schema.data):
        raise _Malformed(f'schema id {schema.id} defined twice differently')
    schemas.setdefault(schema.id, schema)


def _register_channel(schemas, channels, channel):
    if channel.schema_id != 0 and channel.schema_id not in schemas:
        raise _Malformed(f'channel {channel.topic} refers to unknown schema {channel.schema_id}')
    known = channels.get(channel.id)
    if known is not None and (known.topic, known.schema_id) != (
            channel.topic, channel.schema_id):
        raise _Malformed(f'channel id {channel.id} defined twice differently')
    channels.setdefault(channel.id, channel)


@dataclasses.dataclass
class _Segment:
    """A run of messages of one file: a chunk (offset) or a loose message (data)."""

    start: int
    end: int
    file_index: int
    offset: int
    channels: frozenset
    loose: tuple = None


@dataclasses.dataclass
class _FileScan:
    """Everything a validating pass over one MCAP file learned."""

    path: str
    size: int = 0
    profile: str = ''
    library: str = ''
    schemas: dict = dataclasses.field(default_factory=dict)
    channels: dict = dataclasses.field(default_factory=dict)
    segments: list = dataclasses.field(default_factory=list)
    counts: dict = dataclasses.field(default_factory=dict)
    spans: dict = dataclasses.field(default_factory=dict)  # channel -> [first, last] log time
    start_ns: int = 0
    end_ns: int = 0
    message_count: int = 0
    complete: bool = False
    damage_kind: str = ''
    damage_offset: int = 0
    damage_reason: str = ''
    lost_bytes: int = 0

    def damage(self, kind, offset, reason):
        """Record where the readable part of the file ends and why.

        :param kind: 'truncated' or 'corrupt'
        :param offset: file offset of the first byte not read
        :param reason: one-line description
        """
        self.damage_kind = kind
        self.damage_offset = offset
        self.damage_reason = reason
        self.lost_bytes = max(0, self.size - offset)

    def add_messages(self, items):
        """Count (log_time, channel_id) pairs.

        :param items: iterable of (log_time, channel_id)
        """
        counts = self.counts
        spans = self.spans
        for log_time, channel_id in items:
            counts[channel_id] = counts.get(channel_id, 0) + 1
            span = spans.get(channel_id)
            if span is None:
                spans[channel_id] = [log_time, log_time]
            elif log_time > span[1]:
                span[1] = log_time
            elif log_time < span[0]:
                span[0] = log_time
        if items:
            low = min(t for t, _ in items)
            high = max(t for t, _ in items)
            if self.message_count == 0:
                self.start_ns, self.end_ns = low, high
            else:
                self.start_ns = min(self.start_ns, low)
                self.end_ns = max(self.end_ns, high)
            self.message_count += len(items)
            return low, high
        return None


def _scan_file(path, file_index, progress=None, done=0, total=0):
    """Read and validate a whole MCAP file record by record.

    Chunks are decompressed and CRC-checked; the scan stops at the first record that is
    incomplete (truncated file) or does not parse (corruption) and records where and why.

    :param path: the .mcap file
    :param file_index: index of the file within its bag
    :param progress: optional callable(bytes_done, bytes_total)
    :param done: bytes of the bag already scanned (for progress)
    :param total: total bytes of the bag (for progress)
    """
    scan = _FileScan(path=path)
    try:
        scan.size = os.path.getsize(path)
        stream = open(path, 'rb')
    except OSError as exc:
        raise BagError(f'cannot open bag file {path}: {exc.strerror}') from None
    with stream:
        magic = stream.read(8)
        if magic != MCAP_MAGIC:
            if len(magic) < 8 and MCAP_MAGIC.startswith(magic):
                scan.damage('truncated', 0, 'file ends inside the MCAP magic')
                return scan
            raise BagError(f'{path} is not an MCAP file (bad magic bytes)')
        pos = 8
        data_end = False
        statistics = None
        statistics_pos = 0
        while True:
            head = stream.read(9)
            if not head:
                scan.damage('truncated', pos, 'file ends without an MCAP footer')
                break
            if len(head) < 9:
                scan.damage('truncated', pos, 'file ends inside a record header')
                break
            opcode, length = _REC_HEAD.unpack(head)
            name = _OP_NAMES.get(opcode)
            if name is None and opcode < 0x80:
                scan.damage('corrupt', pos, f'invalid record opcode 0x{opcode:02x}')
                break
            if pos == 8 and opcode != _OP_HEADER:
                scan.damage('corrupt', pos, 'first record is not an MCAP Header')
                break
            if pos + 9 + length > scan.size:
                scan.damage('truncated', pos,
                            f'{name or "record"} of {length} bytes runs past the end of file')
                break
            body = stream.read(length)
            if len(body) != length:
                scan.damage('truncated', pos, 'file shrank while being read')
                break
            try:
                if opcode == _OP_CHUNK or opcode == _OP_MESSAGE:
                    if data_end:
                        raise _Malformed(f'{name} record after the DataEnd record')
                    if opcode == _OP_CHUNK:
                        raw = _decompress_chunk(body)
                        items = _walk_chunk(raw, scan.schemas, scan.channels, register=True)
                        span = scan.add_messages(items)
                        if span is not None:
                            scan.segments.append(_Segment(
                                span[0], span[1], file_index, pos,
                                frozenset(c for _, c in items)))
                    else:
                        if length < 22:
                            raise _Malformed('Message record too short')
                        channel_id, _, log_time, _ = _MSG_HEAD.unpack_from(body, 0)
                        if channel_id not in scan.channels:
                            raise _Malformed(f'message for unknown channel id {channel_id}')
                        scan.add_messages([(log_time, channel_id)])
                        scan.segments.append(_Segment(
                            log_time, log_time, file_index, pos, frozenset((channel_id,)),
                            (log_time, channel_id, bytes(body[22:]))))
                elif opcode == _OP_HEADER:
                    if pos != 8:
                        raise _Malformed('second Header record')
                    header = _parse(Header, body)
                    scan.profile, scan.library = header.profile, header.library
                elif opcode == _OP_SCHEMA:
                    _register_schema(scan.schemas, _parse(Schema, body))
                elif opcode == _OP_CHANNEL:
                    _register_channel(scan.schemas, scan.channels, _parse(Channel, body))
                elif opcode == _OP_DATA_END:
                    data_end = True
                elif opcode == _OP_STATISTICS:
                    statistics = _parse(Statistics, body)
                    statistics_pos = pos
            except _Malformed as exc:
                scan.damage('corrupt', pos, str(exc))
                break
            pos += 9 + length
            if progress is not None:
                progress(done + pos, total)
            if opcode == _OP_FOOTER:
                tail = stream.read(8)
                if tail == MCAP_MAGIC:
                    scan.complete = True
                elif len(tail) < 8 and MCAP_MAGIC.startswith(tail):
                    scan.damage('truncated', pos, 'file ends inside the closing magic')
                else:
                    scan.damage('corrupt', pos, 'bad magic bytes after the footer')
                break
        if progress is not None:
            progress(done + scan.size, total)
        if scan.complete and statistics is not None:
            if statistics.message_count != scan.message_count or any(
                    statistics.channel_message_counts.get(cid, 0) != n
                    for cid, n in scan.counts.items()):
                scan.complete = False
                scan.damage('corrupt', statistics_pos,
                            f'statistics list {statistics.message_count} messages but the '
                            f'data section holds {scan.message_count}')
    return scan
