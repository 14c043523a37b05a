"""Atomic file writing shared by the runner (JSON, YAML) and the figures (PNG, PDF)."""
from __future__ import annotations

import os
import tempfile

#: the installed package's folder, its shipped data, and the source checkout it may sit in
PACKAGE_DIR = os.path.dirname(os.path.abspath(__file__))
DATA_DIR = os.path.join(PACKAGE_DIR, "data")
CHECKOUT_DIR = os.path.normpath(os.path.join(PACKAGE_DIR, "..", ".."))



def _umask(folder):
    """The process's file-creation mask, read without changing it (``os.umask`` can only be
    read by setting it, a process-wide change other threads would see): Linux's
    ``/proc/self/status``, else the mode a probe file in ``folder`` is created with."""
    try:
        with open("/proc/self/status", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError):
        pass
    fd, probe = tempfile.mkstemp(prefix=".umask-", dir=folder)
    try:
        os.close(fd)
        os.unlink(probe)
        fd = os.open(probe, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o666)
        os.close(fd)
        return 0o666 & ~os.stat(probe).st_mode & 0o777
    finally:
        try:
            os.unlink(probe)
        except OSError:
            pass


def temporary_beside(path, prefix=".tmp-"):
    """A new empty temporary file in ``path``'s folder, with the permissions an ordinary new file
    would get (mkstemp's 0600 would survive the rename onto ``path``): (fd, temporary path)."""
    d = os.path.dirname(os.path.abspath(path))
    os.makedirs(d, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=prefix, suffix=os.path.basename(path), dir=d)
    os.chmod(tmp, 0o666 & ~_umask(d))
    return fd, tmp


def file_sha256(path):
    """sha256 hex digest of a file's bytes (what a result's cache key records for each input file)."""
    import hashlib

    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()
