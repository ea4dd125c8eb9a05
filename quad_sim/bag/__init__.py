"""Write and read rosbag2 bags (MCAP storage) from already-serialized CDR messages.

This package does not import rclpy: it works on CDR bytes (as returned by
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

Modules, each using only those before it: ``errors`` (BagError), ``definitions`` (message
definitions and type hashes), ``metadata`` (QoS YAML, metadata.yaml), ``writer``
(BagWriter), ``chunk`` (one Chunk record read, checked and walked), ``scan`` (validating one
MCAP file), ``reader`` (BagReader), ``recovery`` (write_metadata, recover_bag,
recover_note).
"""

from quad_sim.bag.definitions import message_definition, type_description_hash
from quad_sim.bag.errors import BagError
from quad_sim.bag.metadata import qos_profile_yaml
from quad_sim.bag.reader import BagReader
from quad_sim.bag.recovery import recover_bag, recover_note, RecoveryReport, write_metadata
from quad_sim.bag.writer import BagWriter

__all__ = [
    'BagError',
    'BagReader',
    'BagWriter',
    'RecoveryReport',
    'message_definition',
    'qos_profile_yaml',
    'recover_bag',
    'recover_note',
    'type_description_hash',
    'write_metadata',
]
