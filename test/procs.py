"""The processes of a test run, read from /proc (Linux)."""

import os


def read_bytes(path):
    """Return the bytes of a file, or None if it cannot be read (a process that is gone)."""
    try:
        with open(path, 'rb') as f:
            return f.read()
    except OSError:
        return None


def children_of(pid):
    """Return {pid: cmdline} of the processes whose parent is pid."""
    out = {}
    for d in os.listdir('/proc'):
        if not d.isdigit():
            continue
        stat = read_bytes(f'/proc/{d}/stat')
        cmd = read_bytes(f'/proc/{d}/cmdline')
        if stat is None or cmd is None:
            continue
        if int(stat.rsplit(b')', 1)[1].split()[1]) == pid:
            out[int(d)] = cmd.replace(b'\0', b' ').decode(errors='replace')
    return out


def alive(pid):
    """Return True if pid is a process that is not a zombie."""
    stat = read_bytes(f'/proc/{pid}/stat')
    return stat is not None and stat.rsplit(b')', 1)[1].split()[0] != b'Z'


def processes_of_run(dom, marker):
    """Return the live processes (pid, command line) whose command line names marker, with
    ROS_DOMAIN_ID=dom in their environment (None: any), other than this one."""
    found = []
    want = f'ROS_DOMAIN_ID={dom}'.encode()
    for d in os.listdir('/proc'):
        if not d.isdigit() or int(d) == os.getpid():
            continue
        env, cmd = read_bytes(f'/proc/{d}/environ'), read_bytes(f'/proc/{d}/cmdline')
        if (cmd and (dom is None or (env and want in env.split(b'\0')))
                and marker.encode() in cmd and alive(d)):
            found.append((int(d), cmd.replace(b'\0', b' ').decode(errors='replace')))
    return found
