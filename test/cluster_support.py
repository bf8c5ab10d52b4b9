"""Helpers of the tests that start a Dask scheduler and workers by hand (study, tune)."""
import signal
import socket
import time


def ctrl_c_default():
    """
    Give a child SIGINT's default action (``preexec_fn``), so Ctrl-C reaches it.

    A child inherits an ignored SIGINT, and a Python child then never raises
    KeyboardInterrupt: the suite run as a background job of a non-interactive
    shell ignores SIGINT, and the Ctrl-C tests would test nothing.
    """
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def free_port() -> int:
    """Return a TCP port on 127.0.0.1 that is free now."""
    with socket.socket() as s:
        s.bind(('127.0.0.1', 0))
        return s.getsockname()[1]


def wait_lines(path, n, proc, timeout=120):
    """Wait until ``path`` has ``n`` lines (a journal's runs) while ``proc`` runs."""
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        if path.exists() and path.read_text().count('\n') >= n:
            return
        assert proc.poll() is None, proc.communicate()
        time.sleep(0.005)
    raise AssertionError(f'{path}: fewer than {n} runs after {timeout} s')
