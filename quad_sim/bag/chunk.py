"""One Chunk record: read at its offset, decompressed and CRC-checked, its records walked.

Reading and decompressing use mcap's own record parser and ``get_chunk_data_stream``; only
the walk over the uncompressed records (:func:`_walk_chunk`) is hand-written, for speed.
"""

import io
import os
import struct

from mcap.data_stream import ReadDataStream
from mcap.exceptions import McapError
from mcap.opcode import Opcode
from mcap.records import Channel, Chunk, Schema
from mcap.stream_reader import CRCValidationError, get_chunk_data_stream

_COMPRESSIONS = ('', 'zstd', 'lz4')
_REC_HEAD = struct.Struct('<BQ')
_MSG_HEAD = struct.Struct('<HIQQ')
_KNOWN_OPCODES = frozenset(int(op) for op in Opcode)
# Errors mcap's record parsers raise on bytes that are not a valid record.
_PARSE_ERRORS = (McapError, struct.error, UnicodeDecodeError, ValueError, KeyError)


class _Malformed(Exception):
    """Bytes inside one record do not parse (internal; becomes a damage report)."""


def _record_name(opcode):
    try:
        return Opcode(opcode).name.title().replace('_', '')
    except ValueError:
        return f'record 0x{opcode:02x}'


def chunk_bytes(chunk):
    """Return the uncompressed records of a Chunk, CRC-checked by mcap's get_chunk_data_stream.

    :param chunk: an mcap.records.Chunk
    :raises _Malformed: unknown compression, data that does not decompress, CRC mismatch
    """
    if chunk.compression not in _COMPRESSIONS:
        raise _Malformed(f'unsupported chunk compression {chunk.compression!r}')
    try:
        stream, size = get_chunk_data_stream(chunk, validate_crc=True)
    except CRCValidationError:
        raise _Malformed('chunk CRC mismatch') from None
    except Exception as exc:  # noqa: B902 - any decompressor error means corrupted data
        raise _Malformed(f'chunk does not decompress ({chunk.compression}): {exc}') from None
    raw = stream.read(size)
    if len(raw) != chunk.uncompressed_size:
        raise _Malformed(f'chunk holds {len(raw)} bytes, its header says '
                         f'{chunk.uncompressed_size}')
    return raw


def load_chunk(stream, offset):
    """Read the Chunk record at a file offset; return its uncompressed, CRC-checked records.

    :param stream: the .mcap file, open for binary reading
    :param offset: file offset of the record (its opcode byte)
    :raises _Malformed: no valid Chunk record there
    """
    stream.seek(offset)
    head = stream.read(_REC_HEAD.size)
    if len(head) != _REC_HEAD.size or head[0] != Opcode.CHUNK:
        raise _Malformed(f'no Chunk record at offset {offset}')
    length = _REC_HEAD.unpack(head)[1]
    if offset + _REC_HEAD.size + length > os.fstat(stream.fileno()).st_size:
        raise _Malformed('Chunk record runs past the end of file')
    return chunk_bytes(_parse(Chunk, stream.read(length)))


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
    """Parse a record body with mcap's record class, strictly (a field never runs short).

    :param cls: mcap.records class with a static read(stream)
    :param body: the record body bytes
    """
    try:
        return cls.read(ReadDataStream(_StrictBytes(body)))
    except _Malformed:
        raise
    except _PARSE_ERRORS as exc:
        raise _Malformed(f'malformed {cls.__name__} record: {exc}') from None


def _walk_chunk(raw, schemas, channels, register, want=None, with_data=False):
    """Parse the records of an uncompressed chunk.

    Hand-written because mcap's breakup_chunk makes a Message object of every message: over
    the 96 chunks of a 50 s bag (350 556 messages) it takes 2.0 s of CPU, this loop 0.25 s
    for (log time, channel) and 0.35 s with the data.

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
    op_message, op_schema, op_channel = (int(Opcode.MESSAGE), int(Opcode.SCHEMA),
                                         int(Opcode.CHANNEL))
    offset = 0
    size = len(raw)
    while offset < size:
        if offset + 9 > size:
            raise _Malformed('record header runs past the end of the chunk')
        opcode, length = unpack_rec(raw, offset)
        start = offset + 9
        end = start + length
        if end > size:
            raise _Malformed(f'{_record_name(opcode)} runs past the end of the chunk')
        if opcode == op_message:
            if length < 22:
                raise _Malformed('Message record too short')
            channel_id, _, log_time, _ = unpack_msg(raw, start)
            if channel_id not in channels:
                raise _Malformed(f'message for unknown channel id {channel_id}')
            if want is None or channel_id in want:
                append((log_time, channel_id, raw[start + 22:end]) if with_data
                       else (log_time, channel_id))
        elif opcode == op_schema:
            if register:
                _register_schema(schemas, _parse(Schema, raw[start:end]))
        elif opcode == op_channel:
            if register:
                _register_channel(schemas, channels, _parse(Channel, raw[start:end]))
        elif opcode < 0x80 and opcode not in _KNOWN_OPCODES:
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
