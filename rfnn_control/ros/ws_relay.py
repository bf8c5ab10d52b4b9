"""
The live view's front door: ``foxglove.websocket.v1`` clients reach foxglove-sdk's server too.

The relay listens where the user asked, renames ``foxglove.websocket.v1`` to
``foxglove.sdk.v1`` in the client's upgrade request and back in the server's
answer, then copies the bytes both ways unchanged; why: docs/visualization.md,
"Which viewers connect". No ROS in here.
"""
from __future__ import annotations

from contextlib import suppress
import re
import socket
import threading

SDK = 'foxglove.sdk.v1'
LEGACY = 'foxglove.websocket.v1'
HEAD_MAX = 64 * 1024          # bytes of an HTTP upgrade request, at most
BUFFER = 256 * 1024
_PROTOCOL = re.compile(rb'(?im)^sec-websocket-protocol:[ \t]*([^\r\n]*)\r\n')


def rename_offer(head: bytes) -> tuple:
    """
    Return (request head for the SDK's server, whether the client spoke the old name).

    A request that offers ``foxglove.sdk.v1`` (or ``v1.1``) is passed as it is;
    one that offers only ``foxglove.websocket.v1`` offers ``foxglove.sdk.v1``
    instead.

    Parameters
    ----------
    head : bytes
        The client's HTTP request head, up to and including the blank line.

    Returns
    -------
    tuple
        (bytes, bool).

    """
    offered = [t.strip() for m in _PROTOCOL.finditer(head)
               for t in m.group(1).decode('latin-1').split(',')]
    if any(t.startswith(SDK) for t in offered) or LEGACY not in offered:
        return head, False
    head = _PROTOCOL.sub(b'', head)
    return head[:-2] + f'Sec-WebSocket-Protocol: {SDK}\r\n\r\n'.encode(), True


def rename_answer(head: bytes) -> bytes:
    """Return the server's 101 answer with ``foxglove.sdk.v1`` renamed to the client's name."""
    return _PROTOCOL.sub(f'Sec-WebSocket-Protocol: {LEGACY}\r\n'.encode(), head, count=1)


class Relay:
    """
    Listen on (host, port) and relay each connection to the SDK's server on ``upstream``.

    Parameters
    ----------
    host : str
        The address the user asked for.
    port : int
        Its port (0: any free one; ``port`` then holds it).
    upstream : tuple
        (host, port) of foxglove-sdk's server.

    """

    def __init__(self, host: str, port: int, upstream: tuple):
        family = socket.AF_INET6 if ':' in host else socket.AF_INET
        self.sock = socket.create_server((host, port), family=family)
        self.port = self.sock.getsockname()[1]
        self.upstream = upstream
        self.legacy = 0              # connections that spoke foxglove.websocket.v1
        self._open = set()
        self._lock = threading.Lock()
        self._running = True
        threading.Thread(target=self._accept, name='ws-relay', daemon=True).start()

    def _accept(self):
        while self._running:
            try:
                client, _ = self.sock.accept()
            except OSError:
                return
            threading.Thread(target=self._serve, args=(client,), daemon=True).start()

    def _serve(self, client):
        server = None
        try:
            head, rest = _read_head(client)
            head, legacy = rename_offer(head)
            server = socket.create_connection(self.upstream)
            with self._lock:
                self._open.update((client, server))
                self.legacy += legacy
            server.sendall(head + rest)
            answer, rest = _read_head(server)
            client.sendall((rename_answer(answer) if legacy else answer) + rest)
            back = threading.Thread(target=_pump, args=(server, client), daemon=True)
            back.start()
            _pump(client, server)
            back.join()
        except OSError:
            pass
        finally:
            for s in (client, server):
                if s is not None:
                    with self._lock:
                        self._open.discard(s)
                    s.close()

    def stop(self):
        """Stop listening and end the open connections."""
        self._running = False
        self.sock.close()
        with self._lock:
            for s in list(self._open):
                with suppress(OSError):
                    s.shutdown(socket.SHUT_RDWR)


def _read_head(sock) -> tuple:
    """Return (HTTP head up to the blank line, the bytes read after it)."""
    buf = b''
    while b'\r\n\r\n' not in buf:
        chunk = sock.recv(4096)
        if not chunk or len(buf) > HEAD_MAX:
            raise OSError('the connection closed during the WebSocket handshake')
        buf += chunk
    end = buf.index(b'\r\n\r\n') + 4
    return buf[:end], buf[end:]


def _pump(src, dst):
    """Copy ``src`` to ``dst`` until either side closes; then close ``dst`` for writing."""
    try:
        with suppress(OSError):
            while True:
                data = src.recv(BUFFER)
                if not data:
                    break
                dst.sendall(data)
    finally:
        with suppress(OSError):
            dst.shutdown(socket.SHUT_WR)
