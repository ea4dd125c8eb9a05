"""Validate one MCAP file and find its chunks with mcap's own readers (for BagReader).

A file with a summary is checked through it: mcap's ``SeekingReader`` gives the header,
schemas, channels, chunk indexes and statistics, and each chunk is read at its index,
decompressed and CRC-checked (``get_chunk_data_stream``). A file without a summary (its
writer was killed) or whose summary disagrees with its chunks is read from the start by
mcap's ``StreamReader``, which stops at the cut or the damage; the record it stopped at tells
whether the file is truncated or corrupt, and where.

Measured on a 50 s circle bag (25 MB, 96 chunks, 350 556 messages): ``StreamReader`` over the
whole file takes 0.49 s of CPU even with ``emit_chunks`` (it parses every MessageIndex record
field by field), the summary and a ``Chunk.read`` at each chunk index 0.01 s; hence the two
ways (decompressing and walking the chunks, 0.4 s, is the same in both).
"""

import dataclasses
import os

from mcap.reader import SeekingReader
from mcap.records import Channel, Chunk, DataEnd, Footer, Header, Message, Schema, Statistics
from mcap.stream_reader import StreamReader

from quad_sim.bag.chunk import _KNOWN_OPCODES, _Malformed, _REC_HEAD, _record_name
from quad_sim.bag.chunk import _register_channel, _register_schema, _walk_chunk
from quad_sim.bag.chunk import chunk_bytes, load_chunk
from quad_sim.bag.errors import BagError

MCAP_MAGIC = b'\x89MCAP0\r\n'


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
        """Count (log_time, channel_id) pairs; return their (first, last) log time or None.

        :param items: list of (log_time, channel_id)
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
        if not items:
            return None
        low = min(t for t, _ in items)
        high = max(t for t, _ in items)
        if self.message_count == 0:
            self.start_ns, self.end_ns = low, high
        else:
            self.start_ns = min(self.start_ns, low)
            self.end_ns = max(self.end_ns, high)
        self.message_count += len(items)
        return low, high

    def add_chunk(self, raw, file_index, offset):
        """Register and count the records of an uncompressed chunk found at a file offset.

        :param raw: the chunk's uncompressed records
        :param file_index: index of the file within its bag
        :param offset: file offset of the Chunk record
        """
        items = _walk_chunk(raw, self.schemas, self.channels, register=True)
        span = self.add_messages(items)
        if span is not None:
            self.segments.append(_Segment(span[0], span[1], file_index, offset,
                                          frozenset(c for _, c in items)))

    def add_loose(self, message, file_index, offset):
        """Count a Message record outside any chunk.

        :param message: the mcap.records.Message
        :param file_index: index of the file within its bag
        :param offset: file offset of the record
        """
        if message.channel_id not in self.channels:
            raise _Malformed(f'message for unknown channel id {message.channel_id}')
        self.add_messages([(message.log_time, message.channel_id)])
        self.segments.append(_Segment(
            message.log_time, message.log_time, file_index, offset,
            frozenset((message.channel_id,)),
            (message.log_time, message.channel_id, message.data)))

    def statistics_disagree(self, statistics):
        """Return True if a Statistics record counts other messages than the scan found.

        :param statistics: the mcap.records.Statistics
        """
        return statistics.message_count != self.message_count or any(
            statistics.channel_message_counts.get(cid, 0) != n
            for cid, n in self.counts.items())


def scan_file(path, file_index, report):
    """Read and validate a whole MCAP file.

    Chunks are decompressed and CRC-checked; a file without a valid summary is read up to
    the first record that is incomplete (truncated file) or does not parse (corruption), and
    the scan records where and why.

    :param path: the .mcap file
    :param file_index: index of the file within its bag
    :param report: callable(bytes of the file done), called with growing values
    :raises BagError: the file cannot be read or is not an MCAP file
    """
    try:
        size = os.path.getsize(path)
        with open(path, 'rb') as stream:
            magic = stream.read(len(MCAP_MAGIC))
            if magic != MCAP_MAGIC:
                if len(magic) < len(MCAP_MAGIC) and MCAP_MAGIC.startswith(magic):
                    scan = _FileScan(path=path, size=size)
                    scan.damage('truncated', 0, 'file ends inside the MCAP magic')
                    return scan
                raise BagError(f'{path} is not an MCAP file (bad magic bytes)')
            scan = _scan_indexed(stream, _FileScan(path=path, size=size), file_index, report)
            if scan is None:
                scan = _scan_stream(stream, _FileScan(path=path, size=size), file_index,
                                    report)
    except OSError as exc:
        raise BagError(f'cannot open bag file {path}: {exc.strerror or exc}') from None
    report(size)
    return scan


def _scan_indexed(stream, scan, file_index, report):
    """Scan a complete file through its summary; None if it has none or the two disagree."""
    try:
        stream.seek(0)
        reader = SeekingReader(stream)
        header = reader.get_header()
        summary = reader.get_summary()
        stream.seek(scan.size - len(MCAP_MAGIC))
        closing = stream.read(len(MCAP_MAGIC))
        if summary is None or summary.statistics is None or closing != MCAP_MAGIC:
            return None
        scan.profile, scan.library = header.profile, header.library
        for schema in summary.schemas.values():
            _register_schema(scan.schemas, schema)
        for channel in summary.channels.values():
            _register_channel(scan.schemas, scan.channels, channel)
        for index in sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset):
            scan.add_chunk(load_chunk(stream, index.chunk_start_offset), file_index,
                           index.chunk_start_offset)
            report(index.chunk_start_offset + index.chunk_length)
    except Exception:  # noqa: B902 - any doubt (even a seek to a bad offset): the stream
        return None     # scan judges the file
    if scan.statistics_disagree(summary.statistics):
        return None     # e.g. messages outside chunks: the stream scan judges
    scan.complete = True
    return scan


def _scan_stream(stream, scan, file_index, report):
    """Scan a file from the start with mcap's StreamReader, stopping at the damage."""
    stream.seek(0)
    pos = len(MCAP_MAGIC)       # file offset of the record being read
    after_footer = data_end = False
    statistics = None
    try:
        records = StreamReader(stream, emit_chunks=True, record_size_limit=scan.size).records
        for record in records:
            pos = _skip_private(stream, pos)
            if pos == len(MCAP_MAGIC) and not isinstance(record, Header):
                raise _Malformed('first record is not an MCAP Header')
            if data_end and isinstance(record, (Chunk, Message)):
                raise _Malformed(f'{type(record).__name__} record after the DataEnd record')
            if isinstance(record, Chunk):
                scan.add_chunk(chunk_bytes(record), file_index, pos)
            elif isinstance(record, Message):
                scan.add_loose(record, file_index, pos)
            elif isinstance(record, Header):
                if pos != len(MCAP_MAGIC):
                    raise _Malformed('second Header record')
                scan.profile, scan.library = record.profile, record.library
            elif isinstance(record, Schema):
                _register_schema(scan.schemas, record)
            elif isinstance(record, Channel):
                _register_channel(scan.schemas, scan.channels, record)
            elif isinstance(record, DataEnd):
                data_end = True
            elif isinstance(record, Statistics):
                statistics, statistics_pos = record, pos
            elif isinstance(record, Footer):
                after_footer = True
            pos = stream.tell()
            report(pos)
    except OSError:
        raise
    except _Malformed as exc:
        scan.damage('corrupt', pos, str(exc))
        return scan
    except Exception as exc:  # noqa: B902 - what mcap raises at the cut or on bad bytes
        scan.damage(*_stopped_at(stream, pos, scan.size, after_footer, exc))
        return scan
    scan.complete = True
    if statistics is not None and scan.statistics_disagree(statistics):
        scan.complete = False
        scan.damage('corrupt', statistics_pos,
                    f'statistics list {statistics.message_count} messages but the '
                    f'data section holds {scan.message_count}')
    return scan


def _skip_private(stream, pos):
    """Return the offset of the record StreamReader yielded, which it read from pos on.

    StreamReader skips a record of an opcode it does not know, as the MCAP spec asks of
    private records (0x80-0xff). An unknown opcode below 0x80 is a damaged byte, and an error
    here: without this peek at each record's 9-byte header (973 records in a 50 s bag), a
    killed 2 s bag with one Chunk opcode flipped read back 1407 messages with a 0.2 s hole,
    warning only of the truncation; with it, 603 messages up to the damage, named.

    :param stream: the file
    :param pos: file offset where the record StreamReader yielded, or a private one, starts
    """
    while True:
        head = os.pread(stream.fileno(), _REC_HEAD.size, pos)
        opcode, length = _REC_HEAD.unpack(head)
        if opcode in _KNOWN_OPCODES:
            return pos
        if opcode < 0x80:
            raise _Malformed(f'invalid record opcode 0x{opcode:02x}')
        pos += _REC_HEAD.size + length


def _stopped_at(stream, pos, size, after_footer, exc):
    """Return (kind, offset, reason) of the record at which StreamReader raised.

    :param stream: the file
    :param pos: file offset of the record StreamReader was reading
    :param size: file size
    :param after_footer: the Footer was read (StreamReader was reading the closing magic)
    :param exc: what StreamReader raised
    """
    stream.seek(pos)
    head = stream.read(_REC_HEAD.size)
    if after_footer:
        if len(head) < len(MCAP_MAGIC) and MCAP_MAGIC.startswith(head):
            return 'truncated', pos, 'file ends inside the closing magic'
        return 'corrupt', pos, 'bad magic bytes after the footer'
    if not head:
        return 'truncated', pos, 'file ends without an MCAP footer'
    if len(head) < _REC_HEAD.size:
        return 'truncated', pos, 'file ends inside a record header'
    opcode, length = _REC_HEAD.unpack(head)
    name = _record_name(opcode)
    if opcode < 0x80 and opcode not in _KNOWN_OPCODES:
        return 'corrupt', pos, f'invalid record opcode 0x{opcode:02x}'
    if pos + _REC_HEAD.size + length > size:
        return 'truncated', pos, f'{name} of {length} bytes runs past the end of file'
    detail = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
    return 'corrupt', pos, f'{name} record does not parse: {detail}'
