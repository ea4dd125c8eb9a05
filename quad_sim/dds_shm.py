"""
The Fast DDS shared-memory files of a graph's processes (under /dev/shm): which a process
uses, which no live process uses, and their removal.

A node that stops cleanly removes its own; one killed by a signal removes none, and the ports
of the others it had open are not removed by their owners either. quad_sim.graph notes the
files of each node while it runs (shm_of) and removes, after the run, those no live process
uses (remove_orphan_shm). Read from /proc: Linux only, and nothing is removed without it.
"""

import os

SHM_DIR = '/dev/shm'          # where Fast DDS keeps its shared-memory segments and ports


def _shm_files(pid):
    """
    Return (mapped, open): the names of the files under SHM_DIR a process maps and those it
    holds open (what of /proc/PID it could read; empty sets for a process that is gone).
    """
    prefix = SHM_DIR + '/'
    mapped, held = set(), set()
    try:
        with open(f'/proc/{pid}/maps', encoding='utf-8', errors='replace') as f:
            for line in f:
                i = line.find(prefix)
                if i >= 0:
                    mapped.add(line[i + len(prefix):].split()[0])
        fds = os.listdir(f'/proc/{pid}/fd')
    except OSError:
        return mapped, held
    for fd in fds:
        try:
            target = os.readlink(f'/proc/{pid}/fd/{fd}')
        except OSError:
            continue
        if target.startswith(prefix):
            held.add(target[len(prefix):])
    return mapped, held


def shm_of(pid):
    """
    Return the names of the Fast DDS shared-memory files under SHM_DIR a process uses: the
    segments and ports it maps, those whose lock file <name>_el it holds open (it owns them),
    with the lock files and the ports' semaphores.

    A process killed by a signal removes none of them, and the ports of the others it had
    open are not removed by their owners either; bringup does (remove_orphan_shm).
    """
    mapped, held = _shm_files(pid)
    out = {n for n in mapped if n.startswith('fastrtps_')}
    out |= {n[:-len('_el')] for n in held if n.startswith('fastrtps_') and n.endswith('_el')}
    return _with_companions(out)


def _with_companions(names):
    """Return names with the lock file of each segment or port and the semaphore of each port
    (a port's semaphore is not kept mapped; it is in use while its port is)."""
    out = set(names)
    for n in names:
        if n.startswith('fastrtps_') and not n.endswith('_el'):
            out.add(n + '_el')
            if n.startswith('fastrtps_port'):
                out.add(f'sem.{n}_mutex')
    return out


def shm_in_use():
    """Return the names of the files under SHM_DIR that a live process maps or holds open,
    with their companions (_with_companions)."""
    used = set()
    for pid in os.listdir('/proc'):
        if pid.isdigit():
            mapped, held = _shm_files(pid)
            used |= mapped | held
    return _with_companions(used)


def remove_orphan_shm(names):
    """Remove those of the SHM_DIR files names that no live process uses; return them."""
    if not names or not os.path.isdir('/proc'):
        return []
    used = shm_in_use()
    removed = []
    for name in sorted(set(names) - used):
        try:
            os.remove(os.path.join(SHM_DIR, name))
            removed.append(name)
        except OSError:
            pass
    return removed
