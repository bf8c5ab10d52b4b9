"""
A warm pytest for the per-mutant runs: the third-party imports once, a fork per mutant.

Importing numpy, numba, hypothesis and pytest takes most of a mutant's run on this
machine; the server imports them once (never ``rfnn_control``, which a mutant changes),
then serves one run at a time on a Unix socket: the client (select_tests.py) sends its
stdio descriptors and the pytest arguments, the server forks, the child runs
``pytest.main`` on them and the exit status goes back. A client that goes away (the
cosmic-ray timeout) takes its child with it. The server's environment (NUMBA_DISABLE_JIT
in particular, read when numba is imported) is the module's.

Usage: python forkserver.py SOCKET
"""
import json
import os
import select
import signal
import socket
import sys

import hypothesis  # noqa: F401
import numba  # noqa: F401
import numpy  # noqa: F401
import pytest
import yaml  # noqa: F401


def serve_one(conn):
    """Run one request in a forked child; answer its exit status."""
    msg, fds, _, _ = socket.recv_fds(conn, 1 << 20, 3)
    request = json.loads(msg.decode())
    pid = os.fork()
    if pid == 0:                                  # the child: the client's stdio, its run
        conn.close()
        for i, fd in enumerate(fds):
            os.dup2(fd, i)
        os.chdir(request['cwd'])
        sys.argv = ['pytest', *request['args']]
        code = pytest.main(request['args'])
        sys.stdout.flush()
        os._exit(int(code))
    for fd in fds:
        os.close(fd)
    while True:
        done, status = os.waitpid(pid, os.WNOHANG)
        if done:
            conn.sendall(str(os.waitstatus_to_exitcode(status)).encode())
            return
        readable, _, _ = select.select([conn], [], [], 0.05)
        if readable and not conn.recv(1, socket.MSG_PEEK):     # the client is gone
            os.kill(pid, signal.SIGKILL)
            os.waitpid(pid, 0)
            return


def main(path) -> int:
    """Serve runs on ``path`` until killed."""
    server = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    if os.path.exists(path):
        os.unlink(path)
    server.bind(path)
    server.listen(1)
    while True:
        conn, _ = server.accept()
        with conn:
            serve_one(conn)


if __name__ == '__main__':
    sys.exit(main(sys.argv[1]))
