"""Repair a bag: rewrite its metadata.yaml, rewrite damaged .mcap files up to the damage."""

import dataclasses
import os
import shutil
import tempfile

from quad_sim.bag.errors import BagError
from quad_sim.bag.metadata import _metadata_dict, _write_metadata_file
from quad_sim.bag.reader import _glob_mcap, BagReader
from quad_sim.bag.writer import BagWriter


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


def recover_note(bag_path):
    """
    Rewrite a bag its recorder did not close (killed, or a failed disk write) into a complete
    one (quad_sim.bag.recover_bag); return the one line saying what was kept.
    """
    try:
        rep = recover_bag(bag_path)
    except BagError as exc:
        return f'the bag was not closed and cannot be recovered here: {exc}'
    if not rep.damaged:
        return f'the bag was complete: {rep.messages} messages'
    dropped = (f', {rep.lost_bytes} bytes of an unfinished chunk dropped' if rep.lost_bytes
               else '')
    return (f'the bag was not closed: recovered {rep.messages} messages up to '
            f't = {rep.end_ns * 1e-9:.3f} s (log time){dropped}; later messages were lost '
            'with the recorder')
