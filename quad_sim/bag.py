"""Write and read rosbag2 bags (MCAP storage) from already-serialized CDR messages.

This module does not import rclpy: it works on CDR bytes (as returned by
``rclpy.serialization.serialize_message``) and on the ``.msg`` files of the ament index.

A bag is a directory holding ``metadata.yaml`` (rosbag2 format version 9, as ROS 2 Jazzy
writes it) and ``<name>_0.mcap`` (MCAP profile ``ros2``, schema encoding ``ros2msg`` with the
full concatenated definitions, message encoding ``cdr``), so that ``ros2 bag info``, Foxglove
and the ``rosbags`` library open it without conversion.

Crash safety: :class:`BagWriter` closes and flushes the current chunk whenever it reaches
``chunk_size`` bytes or spans ``flush_period_ns`` of log time, so a writer killed with SIGKILL
loses at most about one chunk (by default about one second of simulation time).
:class:`BagReader` reads such a truncated bag (no footer, no summary, no ``metadata.yaml``) up
to the damage and says so in :attr:`BagReader.warning`; :func:`recover_bag` rewrites it into a
complete bag that every reader opens.
"""

import dataclasses
import functools
import heapq
import io
import json
import operator
import os
import re
import shutil
import struct
import sys
import tempfile
import threading
import zlib

from mcap.data_stream import ReadDataStream
from mcap.records import Channel, Header, Schema, Statistics
from mcap.writer import CompressionType
from mcap.writer import LIBRARY_IDENTIFIER as _MCAP_LIBRARY
from mcap.writer import Writer as _McapWriter
import yaml

from quad_sim.log_time import check_span as _check_span

try:
    import zstandard
except ImportError:  # pragma: no cover - zstandard is a dependency of the package
    zstandard = None

try:
    import lz4.frame as lz4_frame
except ImportError:  # pragma: no cover - lz4 is optional
    lz4_frame = None

__all__ = [
    'BagError',
    'BagReader',
    'BagWriter',
    'RecoveryReport',
    'message_definition',
    'qos_profile_yaml',
    'recover_bag',
    'type_description_hash',
    'write_metadata',
]

METADATA_VERSION = 9
ROS_DISTRO = 'jazzy'
MCAP_MAGIC = b'\x89MCAP0\r\n'
DEFINITION_SEPARATOR = '=' * 80
MAX_DEFINITION_DEPTH = 50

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
# Bytes a Message record adds to its payload: opcode, length, channel, sequence, two times.
_MESSAGE_OVERHEAD = 1 + 8 + 2 + 4 + 8 + 8
_REC_HEAD = struct.Struct('<BQ')
_MSG_HEAD = struct.Struct('<HIQQ')
_CHUNK_HEAD = struct.Struct('<QQQII')

_COMPRESSIONS = {
    'zstd': CompressionType.ZSTD,
    'lz4': CompressionType.LZ4,
    'none': CompressionType.NONE,
    '': CompressionType.NONE,
}

# rmw's RMW_DURATION_INFINITE, as rosbag2 writes it.
_INFINITE = {'sec': 9223372036, 'nsec': 854775807}

_TYPE_RE = re.compile(
    r'^([A-Za-z][A-Za-z0-9_]*)/(?:([A-Za-z][A-Za-z0-9_]*)/)?([A-Za-z][A-Za-z0-9_]*)$')
# The dependency scan rosbag2 (LocalMessageDefinitionSource) runs over a .msg file.
_MSG_FIELD_TYPE_RE = re.compile(r'(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+')
_PRIMITIVE_TYPES = frozenset((
    'bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8', 'int16', 'uint16',
    'int32', 'uint32', 'int64', 'uint64', 'string'))


class BagError(Exception):
    """A bag cannot be written or read; the message is one line naming the cause."""


class _Malformed(Exception):
    """Bytes inside one record do not parse (internal; becomes a damage report)."""


# --------------------------------------------------------------------------------------------
# Message definitions and type hashes from the ament index
# --------------------------------------------------------------------------------------------

def _prefixes():
    """Return the install prefixes to search: AMENT_PREFIX_PATH entries, then sys.prefix."""
    out = []
    for prefix in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep):
        if prefix and prefix not in out:
            out.append(prefix)
    if sys.prefix not in out:
        out.append(sys.prefix)
    return tuple(out)


def _split_type(msg_type):
    """Split 'pkg/msg/Name' or 'pkg/Name' into (pkg, namespace, Name).

    :param msg_type: the interface type name
    """
    match = _TYPE_RE.match(msg_type) if isinstance(msg_type, str) else None
    if match is None:
        raise BagError(f'invalid message type {msg_type!r}: expected pkg/msg/Name')
    return match.group(1), match.group(2) or 'msg', match.group(3)


def _normalize_type(msg_type):
    """Return msg_type in the 'pkg/msg/Name' form rosbag2 stores.

    :param msg_type: the interface type name, with or without the namespace
    """
    pkg, namespace, name = _split_type(msg_type)
    return f'{pkg}/{namespace}/{name}'


def _find_interface_file(msg_type, ext, prefixes):
    """Return the path of share/<pkg>/<ns>/<Name><ext> in the first prefix holding it.

    :param msg_type: the interface type name
    :param ext: file extension including the dot
    :param prefixes: install prefixes to search, in order
    """
    pkg, namespace, name = _split_type(msg_type)
    for prefix in prefixes:
        candidate = os.path.join(prefix, 'share', pkg, namespace, name + ext)
        if os.path.isfile(candidate):
            return candidate
    return None


def _msg_dependencies(text, package):
    """Return the sorted set of non-primitive field types of a .msg text, as rosbag2 finds them.

    :param text: the .msg file contents
    :param package: the package the .msg belongs to (for unqualified type names)
    """
    deps = set()
    for match in _MSG_FIELD_TYPE_RE.finditer(text):
        field_type = match.group(1)
        if field_type in _PRIMITIVE_TYPES:
            continue
        deps.add(field_type if '/' in field_type else f'{package}/{field_type}')
    return sorted(deps)


@functools.lru_cache(maxsize=None)
def _definition_cached(msg_type, prefixes):
    """Build the concatenated definition text (cached per type and search path).

    :param msg_type: the root type name
    :param prefixes: install prefixes to search
    """
    specs = {}

    def load(type_name):
        if type_name not in specs:
            path = _find_interface_file(type_name, '.msg', prefixes)
            if path is None:
                pkg, namespace, name = _split_type(type_name)
                needed = '' if type_name == msg_type else f' (needed by {msg_type})'
                raise BagError(
                    f'no message definition for {type_name!r}{needed}: '
                    f'share/{pkg}/{namespace}/{name}.msg not found under '
                    f'{os.pathsep.join(prefixes)} (is the package installed and '
                    'AMENT_PREFIX_PATH set?)')
            try:
                with open(path, encoding='utf-8', newline='') as stream:
                    text = stream.read()
            except (OSError, UnicodeDecodeError) as exc:
                raise BagError(f'cannot read message definition {path}: {exc}') from None
            specs[type_name] = (text, _msg_dependencies(text, _split_type(type_name)[0]))
        return specs[type_name]

    seen = set()

    def append_recursive(type_name, depth):
        if depth <= 0:
            raise BagError(f'message definition of {msg_type!r} nests too deeply')
        text, deps = load(type_name)
        result = text
        for dep in deps:
            if dep not in seen:
                seen.add(dep)
                result += f'\n{DEFINITION_SEPARATOR}\nMSG: {dep}\n'
                result += append_recursive(dep, depth - 1)
        return result

    return append_recursive(msg_type, MAX_DEFINITION_DEPTH)


def message_definition(msg_type: str) -> str:
    """Return the full concatenated ros2msg definition of a type, as rosbag2 stores it.

    The text is the type's own .msg file, then for every dependency (depth first, each once,
    dependencies of a file in sorted order) a line of 80 '=', a line 'MSG: pkg/Name' and that
    type's .msg text, exactly like rosbag2's LocalMessageDefinitionSource. The files are looked
    up as share/<pkg>/msg/<Name>.msg under each AMENT_PREFIX_PATH entry and sys.prefix.

    :param msg_type: type name such as 'nav_msgs/msg/Odometry' (or 'nav_msgs/Odometry')
    :raises BagError: if the type name is malformed or a .msg file is not found
    """
    return _definition_cached(_normalize_type(msg_type), _prefixes())


@functools.lru_cache(maxsize=None)
def _type_hash_cached(msg_type, prefixes):
    """Look up the RIHS01 hash of a type in its installed .json type description.

    :param msg_type: type name in 'pkg/msg/Name' form
    :param prefixes: install prefixes to search
    """
    path = _find_interface_file(msg_type, '.json', prefixes)
    if path is None:
        return ''
    try:
        with open(path, encoding='utf-8') as stream:
            doc = json.load(stream)
        for entry in doc.get('type_hashes', []):
            if entry.get('type_name') == msg_type:
                return str(entry.get('hash_string', ''))
    except (OSError, ValueError, AttributeError):
        return ''
    return ''


def type_description_hash(msg_type: str) -> str:
    """Return the RIHS01 type hash of a type from its installed .json file, or ''.

    :param msg_type: type name such as 'nav_msgs/msg/Odometry'
    """
    return _type_hash_cached(_normalize_type(msg_type), _prefixes())


def _enum_name(value, default):
    """Return the lower-case rosbag2 name of an rclpy QoS policy enum (or a string).

    :param value: an rclpy policy enum member, a string, or None
    :param default: the name to use for None
    """
    if value is None:
        return default
    name = getattr(value, 'name', value)
    return str(name).lower()


def _duration(value):
    """Return {'sec', 'nsec'} for an rclpy Duration, a number of ns, or None (infinite).

    :param value: the duration
    """
    if value is None:
        return dict(_INFINITE)
    nanoseconds = int(getattr(value, 'nanoseconds', value))
    return {'sec': nanoseconds // 1_000_000_000, 'nsec': nanoseconds % 1_000_000_000}


def qos_profile_yaml(profile=None, *, depth=10, reliability='reliable',
                     durability='volatile', history='keep_last') -> str:
    """Return an offered_qos_profiles YAML string in the rosbag2 version 9 (Jazzy) format.

    :param profile: an rclpy QoSProfile to describe; when given, the keywords are ignored
    :param depth: history depth
    :param reliability: 'reliable', 'best_effort' or 'system_default'
    :param durability: 'volatile', 'transient_local' or 'system_default'
    :param history: 'keep_last', 'keep_all' or 'system_default'
    """
    if profile is not None:
        entry = {
            'history': _enum_name(profile.history, 'keep_last'),
            'depth': int(profile.depth),
            'reliability': _enum_name(profile.reliability, 'reliable'),
            'durability': _enum_name(profile.durability, 'volatile'),
            'deadline': _duration(profile.deadline),
            'lifespan': _duration(profile.lifespan),
            'liveliness': _enum_name(profile.liveliness, 'automatic'),
            'liveliness_lease_duration': _duration(profile.liveliness_lease_duration),
            'avoid_ros_namespace_conventions': bool(profile.avoid_ros_namespace_conventions),
        }
    else:
        entry = {
            'history': history,
            'depth': int(depth),
            'reliability': reliability,
            'durability': durability,
            'deadline': dict(_INFINITE),
            'lifespan': dict(_INFINITE),
            'liveliness': 'automatic',
            'liveliness_lease_duration': dict(_INFINITE),
            'avoid_ros_namespace_conventions': False,
        }
    return yaml.safe_dump([entry], sort_keys=False, default_flow_style=False)


def _qos_list(qos_yaml):
    """Parse an offered_qos_profiles string into the list metadata.yaml v9 holds.

    :param qos_yaml: the YAML text from the channel metadata ('' for none)
    """
    if not qos_yaml or not qos_yaml.strip():
        return []
    try:
        value = yaml.safe_load(qos_yaml)
    except yaml.YAMLError:
        return []
    return value if isinstance(value, list) else []


# --------------------------------------------------------------------------------------------
# metadata.yaml
# --------------------------------------------------------------------------------------------

@dataclasses.dataclass
class _TopicInfo:
    """What metadata.yaml records about one topic."""

    name: str
    msg_type: str
    qos: str = ''
    type_hash: str = ''
    count: int = 0


@dataclasses.dataclass
class _FileInfo:
    """What metadata.yaml records about one storage file."""

    name: str
    start_ns: int = 0
    end_ns: int = 0
    count: int = 0


def _metadata_dict(files, topics, custom_data=None):
    """Build the rosbag2_bagfile_information mapping (version 9) for a bag.

    :param files: list of _FileInfo, in storage order
    :param topics: list of _TopicInfo
    :param custom_data: optional mapping of strings stored as custom_data
    """
    with_messages = [f for f in files if f.count]
    start = min((f.start_ns for f in with_messages), default=0)
    end = max((f.end_ns for f in with_messages), default=0)
    info = {
        'version': METADATA_VERSION,
        'storage_identifier': 'mcap',
        'duration': {'nanoseconds': end - start},
        'starting_time': {'nanoseconds_since_epoch': start},
        'message_count': sum(f.count for f in files),
        'topics_with_message_count': [
            {
                'topic_metadata': {
                    'name': t.name,
                    'type': t.msg_type,
                    'serialization_format': 'cdr',
                    'offered_qos_profiles': _qos_list(t.qos),
                    'type_description_hash': t.type_hash,
                },
                'message_count': t.count,
            }
            for t in topics
        ],
        'compression_format': '',
        'compression_mode': '',
        'relative_file_paths': [f.name for f in files],
        'files': [
            {
                'path': f.name,
                'starting_time': {'nanoseconds_since_epoch': f.start_ns if f.count else 0},
                'duration': {'nanoseconds': (f.end_ns - f.start_ns) if f.count else 0},
                'message_count': f.count,
            }
            for f in files
        ],
        'custom_data': {str(k): str(v) for k, v in custom_data.items()} if custom_data else None,
        'ros_distro': ROS_DISTRO,
    }
    return {'rosbag2_bagfile_information': info}


def _dump_yaml(data):
    """Dump data as block-style YAML in insertion order.

    :param data: the object to dump
    """
    return yaml.safe_dump(data, sort_keys=False, default_flow_style=False, width=4096)


def _write_metadata_file(bag_dir, metadata):
    """Write metadata.yaml atomically (temporary file, then rename).

    :param bag_dir: the bag directory
    :param metadata: the mapping to write
    """
    path = os.path.join(bag_dir, 'metadata.yaml')
    tmp = path + '.tmp'
    try:
        with open(tmp, 'w', encoding='utf-8') as stream:
            stream.write(_dump_yaml(metadata))
            stream.flush()
            os.fsync(stream.fileno())
        os.replace(tmp, path)
    except OSError as exc:
        raise BagError(f'cannot write {path}: {exc.strerror or exc}') from None


def write_metadata(bag_dir, custom_data=None) -> dict:
    """Scan the .mcap files of a bag directory and (re)write its metadata.yaml.

    The files are every ``*.mcap`` in the directory (natural sort order); they must be complete
    (use :func:`recover_bag` for a damaged bag).

    :param bag_dir: the bag directory
    :param custom_data: optional mapping of strings stored as custom_data
    :returns: the metadata mapping that was written
    :raises BagError: if the directory holds no readable, complete .mcap file
    """
    bag_dir = os.fspath(bag_dir)
    reader = BagReader(bag_dir, recover=False, check_span=False, _files=_glob_mcap(bag_dir))
    metadata = _metadata_dict(reader._file_infos(), reader._topic_infos(), custom_data)
    _write_metadata_file(bag_dir, metadata)
    return metadata


# --------------------------------------------------------------------------------------------
# Writer
# --------------------------------------------------------------------------------------------

def _library_string():
    """Return the MCAP header library string naming this writer."""
    try:
        from importlib.metadata import version
        ours = version('quad_bsmc')
    except Exception:  # noqa: B902 - any failure just means "version unknown"
        ours = 'dev'
    return f'quad_bsmc quad_sim.bag/{ours}; {_MCAP_LIBRARY}'


def _prepare_bag_dir(bag_dir):
    """Create bag_dir (and parents), or accept it if it exists and is empty.

    :param bag_dir: the bag directory
    """
    if os.path.lexists(bag_dir):
        if not os.path.isdir(bag_dir):
            raise BagError(f'cannot create bag directory {bag_dir}: a file of that name exists')
        try:
            entries = os.listdir(bag_dir)
        except OSError as exc:
            raise BagError(f'cannot use bag directory {bag_dir}: {exc.strerror}') from None
        if entries:
            raise BagError(
                f'bag directory {bag_dir} already exists and is not empty '
                f'({len(entries)} entries); choose a new name or remove it')
        return
    try:
        os.makedirs(bag_dir)
    except OSError as exc:
        where = f' ({exc.filename})' if exc.filename and exc.filename != bag_dir else ''
        raise BagError(
            f'cannot create bag directory {bag_dir}: {exc.strerror or exc}{where}') from None


class BagWriter:
    """Write a rosbag2 bag directory with one MCAP file from serialized CDR messages.

    Not thread-safe across processes; calls from several threads are serialized by a lock.
    Use as a context manager or call :meth:`close`; a writer that is never closed (killed)
    leaves a bag that :class:`BagReader` and :func:`recover_bag` read up to the last
    flushed chunk.
    """

    def __init__(self, bag_dir: str, compression: str = 'zstd', chunk_size: int = 1 << 20,
                 flush_period_ns: int = 1_000_000_000):
        """Create the bag directory and start its MCAP file.

        :param bag_dir: directory to create; it must not exist or be an empty directory
        :param compression: chunk compression, 'zstd', 'lz4' or 'none'
        :param chunk_size: close a chunk when it holds about this many uncompressed bytes
        :param flush_period_ns: close a chunk when its messages span this much log time
            (None disables the time bound)
        :raises BagError: if the directory cannot be created or written, or an argument
            is invalid
        """
        if compression not in _COMPRESSIONS:
            raise BagError(
                f'unknown compression {compression!r}: use one of zstd, lz4, none')
        if _COMPRESSIONS[compression] == CompressionType.ZSTD and zstandard is None:
            raise BagError('zstd compression needs the zstandard package')
        if _COMPRESSIONS[compression] == CompressionType.LZ4 and lz4_frame is None:
            raise BagError('lz4 compression needs the lz4 package')
        if not isinstance(chunk_size, int) or chunk_size <= 0:
            raise BagError(f'chunk_size must be a positive int, got {chunk_size!r}')
        if flush_period_ns is not None and (
                not isinstance(flush_period_ns, int) or flush_period_ns < 0):
            raise BagError(f'flush_period_ns must be an int >= 0, got {flush_period_ns!r}')
        bag_dir = os.fspath(bag_dir)
        name = os.path.basename(os.path.normpath(bag_dir))
        if not name or name in ('.', '..'):
            raise BagError(f'invalid bag directory name {bag_dir!r}')
        self.bag_dir = bag_dir
        self.compression = 'none' if compression == '' else compression
        self.path = os.path.join(bag_dir, f'{name}_0.mcap')
        self.counts = {}
        self.topics = {}
        self._chunk_size = chunk_size
        self._flush_period_ns = flush_period_ns
        self._lock = threading.Lock()
        self._closed = True
        self._broken = None
        self._topic_of = {}
        self._topic_infos = []
        self._schema_ids = {}
        self._chunk_t0 = None
        self._chunk_bytes = 0
        self._start_ns = None
        self._end_ns = None
        self._flushed_end_ns = None
        self._size = 0
        _prepare_bag_dir(bag_dir)
        try:
            self._file = open(self.path, 'xb')
        except OSError as exc:
            raise BagError(f'cannot create bag file {self.path}: {exc.strerror}') from None
        # The mcap writer never closes a chunk by itself (huge chunk_size): write() does, so
        # that every closed chunk is also flushed to the operating system.
        self._mcap = _McapWriter(self._file, chunk_size=1 << 62,
                                 compression=_COMPRESSIONS[compression])
        self._closed = False
        try:
            self._mcap.start(profile='ros2', library=_library_string())
            self._mcap.flush()
        except OSError as exc:
            self._fail(exc)

    # ---------------------------------------------------------------- properties
    @property
    def bytes_written(self) -> int:
        """Return the current size of the MCAP file in bytes (written so far)."""
        if self._closed:
            return self._size
        try:
            return self._file.tell()
        except (OSError, ValueError):
            return self._size

    @property
    def closed(self) -> bool:
        """Return True once the writer is closed."""
        return self._closed

    @property
    def failed(self):
        """Return the OSError of a failed disk write (the file is then unfinished), or None."""
        return self._broken

    @property
    def flushed_end_ns(self):
        """Return the largest log time [ns] of the messages in complete chunks on disk, or None.

        After a failed write this is what a reader recovers up to.
        """
        return self._flushed_end_ns

    # ---------------------------------------------------------------- topics
    def add_topic(self, name: str, msg_type: str, qos_profiles_yaml: str = '', *,
                  definition=None, schema_encoding='ros2msg',
                  type_description_hash=None) -> int:
        """Register a topic and return the MCAP channel id to pass to :meth:`write`.

        :param name: topic name, e.g. '/odom'
        :param msg_type: message type, e.g. 'nav_msgs/msg/Odometry'
        :param qos_profiles_yaml: offered QoS profiles as rosbag2 YAML (see qos_profile_yaml)
        :param definition: schema text to store instead of looking it up (used to copy bags)
        :param schema_encoding: schema encoding of ``definition``
        :param type_description_hash: RIHS01 hash to store (default: from the .json file)
        :raises BagError: if the type is unknown, the QoS text is not a YAML list, or the
            topic exists with another type
        """
        if not isinstance(name, str) or not name:
            raise BagError(f'invalid topic name {name!r}')
        msg_type = _normalize_type(msg_type)
        qos_profiles_yaml = qos_profiles_yaml or ''
        if not isinstance(qos_profiles_yaml, str):
            raise BagError(f'qos_profiles_yaml for {name} must be a YAML string')
        if qos_profiles_yaml.strip():
            try:
                parsed = yaml.safe_load(qos_profiles_yaml)
            except yaml.YAMLError as exc:
                raise BagError(f'qos_profiles_yaml for {name} is not valid YAML: '
                               f'{str(exc).splitlines()[0]}') from None
            if not isinstance(parsed, list):
                raise BagError(f'qos_profiles_yaml for {name} must be a YAML list of profiles')
        with self._lock:
            self._check_open()
            if name in self.topics:
                if self.topics[name] != msg_type:
                    raise BagError(f'topic {name} already added with type {self.topics[name]}')
                return next(cid for cid, topic in self._topic_of.items() if topic == name)
            if definition is None:
                definition = message_definition(msg_type)
            if type_description_hash is None:
                type_description_hash = _type_hash_cached(msg_type, _prefixes())
            schema_key = (msg_type, schema_encoding, definition)
            try:
                schema_id = self._schema_ids.get(schema_key)
                if schema_id is None:
                    schema_id = self._mcap.register_schema(
                        name=msg_type, encoding=schema_encoding, data=definition.encode())
                    self._schema_ids[schema_key] = schema_id
                    self._chunk_bytes += 64 + len(definition)
                channel_id = self._mcap.register_channel(
                    topic=name, message_encoding='cdr', schema_id=schema_id,
                    metadata={'offered_qos_profiles': qos_profiles_yaml,
                              'topic_type_hash': type_description_hash})
            except OSError as exc:
                self._fail(exc)
            self._chunk_bytes += 64 + len(name) + len(qos_profiles_yaml)
            self._topic_of[channel_id] = name
            self.topics[name] = msg_type
            self.counts[name] = 0
            self._topic_infos.append(
                _TopicInfo(name, msg_type, qos_profiles_yaml, type_description_hash))
            return channel_id

    # ---------------------------------------------------------------- writing
    def write(self, channel_id: int, log_time_ns: int, data: bytes,
              publish_time_ns=None) -> None:
        """Append one serialized message.

        :param channel_id: id returned by :meth:`add_topic`
        :param log_time_ns: log time (simulation time) in nanoseconds, an int >= 0
        :param data: the CDR-serialized message
        :param publish_time_ns: publish time in ns (default: log_time_ns)
        :raises BagError: on a bad argument, a closed writer or a failed disk write
        """
        with self._lock:
            if self._closed:
                raise BagError(f'bag {self.bag_dir} is closed')
            topic = self._topic_of.get(channel_id)
            if topic is None:
                raise BagError(f'unknown channel id {channel_id!r} (use add_topic first)')
            try:
                log_time_ns = operator.index(log_time_ns)
                publish_time_ns = (log_time_ns if publish_time_ns is None
                                   else operator.index(publish_time_ns))
            except TypeError:
                raise BagError('log_time_ns and publish_time_ns must be ints (nanoseconds), '
                               f'got {log_time_ns!r}, {publish_time_ns!r}') from None
            if log_time_ns < 0 or publish_time_ns < 0:
                raise BagError(f'negative time {log_time_ns} ns on {topic}')
            if not isinstance(data, (bytes, bytearray, memoryview)):
                raise BagError(f'data for {topic} must be bytes, got {type(data).__name__}')
            count = self.counts[topic] + 1
            self._mcap.add_message(channel_id, log_time_ns, data, publish_time_ns,
                                   count & 0xFFFFFFFF)
            self.counts[topic] = count
            if self._start_ns is None:
                self._start_ns = self._end_ns = log_time_ns
            elif log_time_ns < self._start_ns:
                self._start_ns = log_time_ns
            elif log_time_ns > self._end_ns:
                self._end_ns = log_time_ns
            if self._chunk_t0 is None:
                self._chunk_t0 = log_time_ns
            self._chunk_bytes += _MESSAGE_OVERHEAD + len(data)
            if (self._chunk_bytes >= self._chunk_size
                    or (self._flush_period_ns is not None
                        and log_time_ns - self._chunk_t0 >= self._flush_period_ns)):
                self._flush_locked()

    def flush(self) -> None:
        """Close the current chunk (if it holds messages) and flush it to the file."""
        with self._lock:
            self._check_open()
            self._flush_locked()

    def close(self) -> None:
        """Finish the MCAP file (summary, footer) and write metadata.yaml; idempotent.

        :raises BagError: if the final writes fail (the file then stays recoverable)
        """
        with self._lock:
            if self._closed:
                return
            self._closed = True
            metadata = None
            try:
                if self._broken is None:
                    self._mcap.flush()
                    metadata = _metadata_dict(
                        [self._file_info()], self._topic_info_list())
                    self._mcap.add_metadata('rosbag2', {
                        'serialized_metadata':
                            _dump_yaml(metadata['rosbag2_bagfile_information'])})
                    self._mcap.finish()
                    self._file.flush()
                    os.fsync(self._file.fileno())
                self._size = self._file.tell()
            except OSError as exc:
                self._broken = exc
                raise BagError(
                    f'finishing bag file {self.path} failed: {exc.strerror or exc}; '
                    'the file is left unfinished (see recover_bag)') from None
            finally:
                try:
                    self._file.close()
                except OSError:
                    pass
            if self._broken is not None:
                raise BagError(f'bag file {self.path} is unfinished after an earlier write '
                               f'error ({self._broken}); see recover_bag')
            _write_metadata_file(self.bag_dir, metadata)

    def __enter__(self):
        """Return self for use in a with statement."""
        return self

    def __exit__(self, exc_type, exc, tb):
        """Close the bag, also when the block raised."""
        self.close()

    # ---------------------------------------------------------------- internals
    def _check_open(self):
        if self._closed:
            raise BagError(f'bag {self.bag_dir} is closed')
        if self._broken is not None:
            raise BagError(f'bag {self.bag_dir} failed earlier: {self._broken}')

    def _fail(self, exc):
        """Remember a disk failure and raise it as BagError.

        :param exc: the OSError
        """
        self._broken = exc
        raise BagError(f'writing bag file {self.path} failed: {exc.strerror or exc}') from None

    def _flush_locked(self):
        if self._broken is not None:
            raise BagError(f'bag {self.bag_dir} failed earlier: {self._broken}')
        try:
            self._mcap.flush()
        except OSError as exc:
            self._fail(exc)
        self._chunk_t0 = None
        self._chunk_bytes = 0
        self._flushed_end_ns = self._end_ns

    def _file_info(self):
        count = sum(self.counts.values())
        return _FileInfo(os.path.basename(self.path), self._start_ns or 0,
                         self._end_ns or 0, count)

    def _topic_info_list(self):
        for info in self._topic_infos:
            info.count = self.counts[info.name]
        return list(self._topic_infos)


# --------------------------------------------------------------------------------------------
# Reader
# --------------------------------------------------------------------------------------------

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


def _natural_key(name):
    return [int(part) if part.isdigit() else part for part in re.split(r'(\d+)', name)]


def _glob_mcap(bag_dir):
    """Return the .mcap files of a directory in natural order.

    :param bag_dir: the directory
    """
    try:
        names = [n for n in os.listdir(bag_dir) if n.endswith('.mcap')
                 and os.path.isfile(os.path.join(bag_dir, n))]
    except OSError as exc:
        raise BagError(f'cannot list bag directory {bag_dir}: {exc.strerror}') from None
    if not names:
        raise BagError(f'{bag_dir} holds no .mcap file: not an MCAP bag')
    return [os.path.join(bag_dir, n) for n in sorted(names, key=_natural_key)]


def _bag_files(bag):
    """Return (files, note) for a bag directory or a single .mcap file.

    :param bag: path to a bag directory or an .mcap file
    """
    if os.path.isfile(bag):
        return [bag], ''
    if not os.path.isdir(bag):
        raise BagError(f'no bag at {bag}: no such file or directory')
    meta_path = os.path.join(bag, 'metadata.yaml')
    if not os.path.exists(meta_path):
        return _glob_mcap(bag), ''
    try:
        with open(meta_path, encoding='utf-8') as stream:
            info = yaml.safe_load(stream)['rosbag2_bagfile_information']
        storage = info.get('storage_identifier', 'mcap')
        mode = str(info.get('compression_mode', '') or '').lower()
        names = list(info['relative_file_paths'])
    except (OSError, yaml.YAMLError, KeyError, TypeError, AttributeError) as exc:
        detail = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        return _glob_mcap(bag), f'metadata.yaml unreadable ({detail}); read the .mcap files'
    if storage != 'mcap':
        raise BagError(f'{bag} uses storage {storage!r}; only mcap bags are supported')
    if mode not in ('', 'none'):
        raise BagError(f'{bag} uses {mode} compression mode; only chunk-compressed MCAP '
                       'is supported')
    files = [os.path.join(bag, os.path.basename(str(n))) for n in names]
    missing = [f for f in files if not os.path.isfile(f)]
    if missing:
        raise BagError(f'{bag}: metadata.yaml lists missing file(s) '
                       f'{", ".join(os.path.basename(m) for m in missing)}')
    if not files:
        return _glob_mcap(bag), ''
    return files, ''


class BagReader:
    """Read a rosbag2 MCAP bag (directory or single .mcap file), also a damaged one.

    Opening scans and validates every file (chunks are decompressed and CRC-checked), so that
    :attr:`counts`, :attr:`start_ns`, :attr:`end_ns`, :attr:`recovered` and :attr:`warning`
    are final once the constructor returns. A file that ends early (writer killed: no footer,
    partial last chunk) or is corrupted is read up to the damage when ``recover`` is True;
    otherwise a :class:`BagError` names the file and the offset.

    Attributes: ``topics`` (topic -> type), ``counts`` (topic -> messages), ``spans`` (topic ->
    (first, last) log time, for topics with messages), ``start_ns`` and
    ``end_ns`` (first and last log time, 0 for an empty bag), ``message_count``, ``files``,
    ``recovered``, ``lost_bytes``, ``warning`` (one line, or None), ``topic_metadata``
    (topic -> {'type', 'offered_qos_profiles', 'type_description_hash'}).
    """

    def __init__(self, bag: str, recover: bool = True, progress=None, *, check_span=True,
                 _files=None):
        """Open and validate a bag.

        :param bag: a bag directory (metadata.yaml optional) or a single .mcap file
        :param recover: read damaged files up to the damage instead of raising
        :param progress: optional callable(bytes_done, bytes_total) called while scanning
        :param check_span: refuse a bag whose log times run outside its simulated span (past
            its last /clock by more than quad_sim.log_time.MAX_LEAD_NS)
        :raises BagError: if the bag cannot be read (or is damaged and recover is False, or
            its log times are not all simulation time and check_span is True)
        """
        bag = os.fspath(bag)
        self.bag = bag
        if _files is not None:
            files, note = list(_files), ''
        else:
            files, note = _bag_files(bag)
        self.files = files
        total = 0
        for path in files:
            try:
                total += os.path.getsize(path)
            except OSError as exc:
                raise BagError(f'cannot open bag file {path}: {exc.strerror}') from None
        self._scans = []
        done = 0
        for index, path in enumerate(files):
            scan = _scan_file(path, index, progress, done, total)
            done += scan.size
            if scan.damage_kind and not recover:
                hint = ('; open it with recover=True or run recover_bag'
                        if scan.damage_kind == 'truncated' else '')
                raise BagError(f'{path}: {scan.damage_reason} at offset {scan.damage_offset}'
                               f'{hint}')
            self._scans.append(scan)
        self.topics = {}
        self.counts = {}
        self.spans = {}
        self.topic_metadata = {}
        self._topic_of = []
        for scan in self._scans:
            topic_of = {}
            for channel_id, channel in scan.channels.items():
                schema = scan.schemas.get(channel.schema_id)
                msg_type = schema.name if schema is not None else ''
                known = self.topics.get(channel.topic)
                if known is not None and known != msg_type:
                    raise BagError(f'topic {channel.topic} has type {known} and {msg_type} '
                                   f'in {os.path.basename(scan.path)}')
                if known is None:
                    self.topics[channel.topic] = msg_type
                    self.counts[channel.topic] = 0
                    self.topic_metadata[channel.topic] = {
                        'type': msg_type,
                        'offered_qos_profiles': channel.metadata.get('offered_qos_profiles', ''),
                        'type_description_hash': channel.metadata.get('topic_type_hash', ''),
                    }
                self.counts[channel.topic] += scan.counts.get(channel_id, 0)
                span = scan.spans.get(channel_id)
                if span is not None:
                    known_span = self.spans.get(channel.topic)
                    self.spans[channel.topic] = (tuple(span) if known_span is None else
                                                 (min(known_span[0], span[0]),
                                                  max(known_span[1], span[1])))
                topic_of[channel_id] = channel.topic
            self._topic_of.append(topic_of)
        with_messages = [s for s in self._scans if s.message_count]
        self.start_ns = min((s.start_ns for s in with_messages), default=0)
        self.end_ns = max((s.end_ns for s in with_messages), default=0)
        self.message_count = sum(s.message_count for s in self._scans)
        damaged = [s for s in self._scans if s.damage_kind]
        self.recovered = bool(damaged)
        self.lost_bytes = sum(s.lost_bytes for s in damaged)
        self.warning = self._make_warning(damaged, note)
        if check_span:
            outside = _check_span(self.spans)
            if outside is not None:
                raise BagError(f'{bag}: {outside}')

    def _make_warning(self, damaged, note):
        parts = [note] if note else []
        upto = (f' up to t={self.end_ns / 1e9:.2f} s' if self.message_count else '')
        for scan in damaged:
            name = os.path.basename(scan.path)
            if scan.damage_kind == 'truncated':
                parts.append(
                    f'bag truncated (writer killed?): recovered {self.message_count} messages'
                    f'{upto}, {scan.lost_bytes} trailing bytes lost ({name}: '
                    f'{scan.damage_reason} at offset {scan.damage_offset})')
            else:
                parts.append(
                    f'bag damaged: {scan.damage_reason} in {name} at offset '
                    f'{scan.damage_offset}; recovered {self.message_count} messages{upto}, '
                    f'{scan.lost_bytes} bytes from there on not read')
        return '; '.join(parts) if parts else None

    @property
    def duration_ns(self) -> int:
        """Return end_ns - start_ns (0 for an empty bag)."""
        return self.end_ns - self.start_ns

    def __enter__(self):
        """Return self for use in a with statement."""
        return self

    def __exit__(self, exc_type, exc, tb):
        """Nothing to release: files are opened only while iterating."""
        return None

    # ---------------------------------------------------------------- iteration
    def _wanted(self, topics):
        if topics is None:
            return [None] * len(self._scans)
        if isinstance(topics, str):
            topics = [topics]
        topics = set(topics)
        return [frozenset(cid for cid, t in topic_of.items() if t in topics)
                for topic_of in self._topic_of]

    def _load_segment(self, stream, scan, segment, want):
        if segment.loose is not None:
            log_time, channel_id, data = segment.loose
            if want is None or channel_id in want:
                return [(log_time, channel_id, data)]
            return []
        try:
            stream.seek(segment.offset)
            head = stream.read(9)
            opcode, length = _REC_HEAD.unpack(head)
            body = stream.read(length)
            if opcode != _OP_CHUNK or len(body) != length:
                raise _Malformed('record changed')
            raw = _decompress_chunk(body)
            items = _walk_chunk(raw, scan.schemas, scan.channels, register=False,
                                want=want, with_data=True)
        except (_Malformed, struct.error, OSError) as exc:
            raise BagError(f'{scan.path}: chunk at offset {segment.offset} unreadable on '
                           f'second read (file changed since opened?): {exc}') from None
        return items

    def _iter(self, topics=None):
        """Yield (log_time, file_index, channel_id, data) in log-time order.

        :param topics: topic names to read (None: all)
        """
        wanted = self._wanted(topics)
        segments = [s for scan, want in zip(self._scans, wanted) for s in scan.segments
                    if want is None or not want.isdisjoint(s.channels)]
        segments.sort(key=lambda s: (s.start, s.file_index, s.offset))
        streams = {}
        heap = []
        tiebreak = 0
        try:
            for k, segment in enumerate(segments):
                while heap and heap[0][0] <= segment.start:
                    item = heapq.heappop(heap)
                    yield item[0], item[2], item[3], item[4]
                index = segment.file_index
                if segment.loose is None and index not in streams:
                    try:
                        streams[index] = open(self._scans[index].path, 'rb')
                    except OSError as exc:
                        raise BagError(f'cannot open bag file {self._scans[index].path}: '
                                       f'{exc.strerror}') from None
                items = self._load_segment(streams.get(index), self._scans[index], segment,
                                           wanted[index])
                if any(items[i][0] > items[i + 1][0] for i in range(len(items) - 1)):
                    items.sort(key=operator.itemgetter(0))
                following = segments[k + 1].start if k + 1 < len(segments) else None
                if not heap and (following is None or segment.end <= following):
                    for log_time, channel_id, data in items:
                        yield log_time, index, channel_id, data
                else:
                    for log_time, channel_id, data in items:
                        heapq.heappush(heap, (log_time, tiebreak, index, channel_id, data))
                        tiebreak += 1
            while heap:
                item = heapq.heappop(heap)
                yield item[0], item[2], item[3], item[4]
        finally:
            for stream in streams.values():
                stream.close()

    def messages(self, topics=None):
        """Yield (topic, log_time_ns, data_bytes) in log-time order.

        :param topics: topic name or names to read (None: all)
        """
        topic_of = self._topic_of
        for log_time, index, channel_id, data in self._iter(topics):
            yield topic_of[index][channel_id], log_time, data

    def decode(self, topics=None):
        """Yield (topic, log_time_ns, msg), decoding CDR with the bag's own schemas.

        Messages are decoded by mcap_ros2's DecoderFactory (dynamic types built from the
        stored definitions; no rclpy needed); fields are attributes as in rclpy messages.

        :param topics: topic name or names to read (None: all)
        :raises BagError: if a topic has no ros2msg schema or its schema does not parse
        """
        from mcap_ros2.decoder import DecoderFactory
        factories = [DecoderFactory() for _ in self._scans]
        decoders = {}
        topic_of = self._topic_of
        for log_time, index, channel_id, data in self._iter(topics):
            decoder = decoders.get((index, channel_id))
            topic = topic_of[index][channel_id]
            if decoder is None:
                scan = self._scans[index]
                channel = scan.channels[channel_id]
                schema = scan.schemas.get(channel.schema_id)
                try:
                    decoder = factories[index].decoder_for(channel.message_encoding, schema)
                except Exception as exc:  # noqa: B902 - schema parse errors of any kind
                    raise BagError(f'cannot build a decoder for {topic}: {exc}') from None
                if decoder is None:
                    raise BagError(f'cannot decode {topic}: encoding '
                                   f'{channel.message_encoding!r} with schema encoding '
                                   f'{schema.encoding if schema else None!r}')
                decoders[(index, channel_id)] = decoder
            try:
                msg = decoder(data)
            except Exception as exc:  # noqa: B902 - CDR errors of any kind
                raise BagError(f'cannot decode a {self.topics[topic]} message on {topic} at '
                               f't={log_time} ns: {exc}') from None
            yield topic, log_time, msg

    # ---------------------------------------------------------------- for metadata/recovery
    def _file_infos(self):
        return [_FileInfo(os.path.basename(s.path), s.start_ns, s.end_ns, s.message_count)
                for s in self._scans]

    def _topic_infos(self):
        return [_TopicInfo(t, self.topics[t], m['offered_qos_profiles'],
                           m['type_description_hash']
                           or _type_hash_cached(self.topics[t], _prefixes()),
                           self.counts[t])
                for t, m in self.topic_metadata.items()]

    def _iter_file(self, index):
        """Yield (channel_id, log_time, data) of one file in file order.

        :param index: file index
        """
        scan = self._scans[index]
        with open(scan.path, 'rb') as stream:
            for segment in scan.segments:
                for log_time, channel_id, data in self._load_segment(stream, scan, segment,
                                                                     None):
                    yield channel_id, log_time, data


# --------------------------------------------------------------------------------------------
# Recovery
# --------------------------------------------------------------------------------------------

@dataclasses.dataclass
class RecoveryReport:
    """What :func:`recover_bag` found and did."""

    bag: str
    damaged: bool
    messages: int
    counts: dict
    lost_bytes: int
    start_ns: int
    end_ns: int
    warning: str = None
    rewritten: list = dataclasses.field(default_factory=list)

    def __str__(self):
        """Return a one-line summary."""
        if not self.damaged:
            return f'{self.bag}: intact, {self.messages} messages; metadata.yaml rewritten'
        return (f'{self.bag}: recovered {self.messages} messages up to '
                f't={self.end_ns / 1e9:.2f} s, {self.lost_bytes} damaged bytes dropped, '
                f'rewrote {len(self.rewritten)} file(s)')


def recover_bag(bag_dir, backup: bool = False) -> RecoveryReport:
    """Rewrite a truncated or damaged bag into a complete one other readers can open.

    Every damaged .mcap file is rewritten (complete chunks up to the damage, new summary and
    footer) and replaces the original; then metadata.yaml is (re)written. A bag that is intact
    only gets a fresh metadata.yaml. A single .mcap file path is rewritten in place.

    :param bag_dir: the bag directory (or a single .mcap file)
    :param backup: keep each damaged original as <file>.damaged
    :returns: a RecoveryReport
    :raises BagError: if the bag cannot be read or rewritten
    """
    bag_dir = os.fspath(bag_dir)
    single = os.path.isfile(bag_dir)
    if single:
        files = [bag_dir]
    elif os.path.isdir(bag_dir):
        files = _glob_mcap(bag_dir)
    else:
        raise BagError(f'no bag at {bag_dir}: no such file or directory')
    reader = BagReader(bag_dir, recover=True, check_span=False, _files=files)
    report = RecoveryReport(bag_dir, reader.recovered, reader.message_count, dict(reader.counts),
                            reader.lost_bytes, reader.start_ns, reader.end_ns, reader.warning)
    work_root = os.path.dirname(bag_dir) if single else bag_dir
    for index, scan in enumerate(reader._scans):
        if not scan.damage_kind:
            continue
        tmp_root = tempfile.mkdtemp(prefix='.recover-', dir=work_root)
        try:
            name = os.path.splitext(os.path.basename(scan.path))[0]
            writer = BagWriter(os.path.join(tmp_root, name))
            mapping = {}
            for channel_id, channel in sorted(scan.channels.items()):
                schema = scan.schemas.get(channel.schema_id)
                if schema is None:
                    continue
                mapping[channel_id] = writer.add_topic(
                    channel.topic, schema.name,
                    channel.metadata.get('offered_qos_profiles', ''),
                    definition=schema.data.decode('utf-8', 'replace'),
                    schema_encoding=schema.encoding,
                    type_description_hash=channel.metadata.get('topic_type_hash', ''))
            for channel_id, log_time, data in reader._iter_file(index):
                new_id = mapping.get(channel_id)
                if new_id is not None:
                    writer.write(new_id, log_time, data)
            writer.close()
            if backup:
                os.replace(scan.path, scan.path + '.damaged')
            os.replace(writer.path, scan.path)
            report.rewritten.append(scan.path)
        except OSError as exc:
            raise BagError(f'recovering {scan.path} failed: {exc.strerror or exc}') from None
        finally:
            shutil.rmtree(tmp_root, ignore_errors=True)
    if not single:
        write_metadata(bag_dir)
    return report
