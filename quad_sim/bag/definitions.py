"""Message definitions and RIHS01 type hashes of ROS 2 types, from the ament index.

The definition is what rosbag2 stores as a channel's schema (encoding ``ros2msg``): the
type's ``.msg`` file followed by those of its dependencies; the type hash comes from the
type's installed ``.json`` type description. No rclpy is needed.
"""

import functools
import json
import os
import re
import sys

from quad_sim.bag.errors import BagError

DEFINITION_SEPARATOR = '=' * 80
MAX_DEFINITION_DEPTH = 50

_TYPE_RE = re.compile(
    r'^([A-Za-z][A-Za-z0-9_]*)/(?:([A-Za-z][A-Za-z0-9_]*)/)?([A-Za-z][A-Za-z0-9_]*)$')
# The dependency scan rosbag2 (LocalMessageDefinitionSource) runs over a .msg file.
_MSG_FIELD_TYPE_RE = re.compile(r'(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+')
_PRIMITIVE_TYPES = frozenset((
    'bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8', 'int16', 'uint16',
    'int32', 'uint32', 'int64', 'uint64', 'string'))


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
