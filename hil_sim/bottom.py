"""The host side of the emulator's links: pty, TCP and the observer socket.

This is the only module of ``hil_sim`` that touches ptys, sockets or termios
(Zephyr's ``uart_native_pty_bottom.c`` habit): everything above it sees bytes
and JSON objects. It never blocks except in :meth:`Bottom.wait`, which the
runner calls to sleep until a deadline or until a file descriptor is readable.

Links
  - ``PtyLink``: a pty pair in raw mode. The emulator keeps the slave open so the
    master never sees a hangup while no host is attached; a stable symlink
    (``/tmp/manduca-sim/ttySIM0`` by default) points at the slave. ``unplug()``
    closes both ends and removes the symlink (the host's open port fails like an
    unplugged USB cable); ``plug()`` opens a new pty under the same symlink.
  - ``TcpLink``: a TCP server on 127.0.0.1 only; one host at a time (a new
    connection replaces the old one), ``socket://127.0.0.1:PORT`` for pyserial.
  - ``ObserverServer``: JSON lines on 127.0.0.1, any number of clients.
"""

from __future__ import annotations

import contextlib
import errno
import json
import os
import select
import socket
import tty

from host.errors import UsageError

LOCALHOST = "127.0.0.1"
_READ_CHUNK = 4096
_MAX_LINE = 64 * 1024  # an observer request longer than this is refused


def _set_nonblocking(fd: int) -> None:
    os.set_blocking(fd, False)


def _replace_symlink(target: str, link: str) -> None:
    """Point ``link`` at ``target`` atomically (create a temp link, rename it over).

    Only a symlink is ever replaced (a stale one from an emulator that died): any other
    file at ``link`` is the user's, so it is refused, never overwritten."""
    hint = "give --symlink a new path in a writable folder, or 'none' for no link"
    if os.path.lexists(link) and not os.path.islink(link):
        raise UsageError(f"the pty symlink {link} already exists and is not a symlink", hint)
    folder, tmp = os.path.dirname(link) or ".", f"{link}.{os.getpid()}.tmp"
    if os.path.lexists(folder) and not os.path.isdir(folder):
        raise UsageError(f"cannot create the pty symlink {link}: {folder} is not a folder", hint)
    try:
        os.makedirs(folder, exist_ok=True)
        if os.path.islink(tmp):
            os.unlink(tmp)
        os.symlink(target, tmp)
        os.replace(tmp, link)
    except OSError as e:
        if os.path.islink(tmp):
            with contextlib.suppress(OSError):
                os.unlink(tmp)
        raise UsageError(f"cannot create the pty symlink {link}: {e.strerror or e}",
                         hint) from e


def _remove_symlink(link: str, target: str) -> None:
    """Remove ``link`` only if it is still our symlink to ``target`` (another emulator, or
    the user, may own that path now)."""
    try:
        if os.path.islink(link) and os.readlink(link) == target:
            os.unlink(link)
    except OSError:
        pass


class PtyLink:
    """A raw pty pair; ``path`` is the slave the host opens."""

    def __init__(self, symlink: str | None) -> None:
        self.symlink = symlink
        self.master: int | None = None
        self._slave: int | None = None
        self.path: str | None = None
        self.plug()

    @property
    def connected(self) -> bool:
        return self.master is not None

    def plug(self) -> None:
        """Open a new pty pair (raw, non-blocking master) and point the symlink at it."""
        if self.master is not None:
            return
        master, slave = os.openpty()
        tty.setraw(slave)
        _set_nonblocking(master)
        self.master, self._slave = master, slave
        self.path = os.ttyname(slave)
        if self.symlink:
            try:
                _replace_symlink(self.path, self.symlink)
            except BaseException:
                self.unplug()
                raise

    def unplug(self) -> None:
        """Close both ends and remove the symlink: the host's port goes dead."""
        if self.master is None:
            return
        if self.symlink and self.path:
            _remove_symlink(self.symlink, self.path)
        for fd in (self.master, self._slave):
            with contextlib.suppress(OSError):
                os.close(fd)  # type: ignore[arg-type]
        self.master = self._slave = None

    def fds(self) -> list[int]:
        return [self.master] if self.master is not None else []

    def read(self) -> bytes:
        """Every byte the host wrote so far (b'' if none)."""
        if self.master is None:
            return b""
        chunks = []
        for _ in range(64):  # bounded: at most 256 KiB per call
            try:
                data = os.read(self.master, _READ_CHUNK)
            except BlockingIOError:
                break
            except OSError as e:  # EIO: no slave open (cannot happen while we hold it)
                if e.errno == errno.EIO:
                    break
                raise
            if not data:
                break
            chunks.append(data)
            if len(data) < _READ_CHUNK:
                break
        return b"".join(chunks)

    def write(self, data: bytes) -> int:
        """Write what the pty buffer takes; returns the count (the rest is lost, like a UART
        with nobody listening)."""
        if self.master is None or not data:
            return 0
        written = 0
        while written < len(data):
            try:
                n = os.write(self.master, data[written:])
            except (BlockingIOError, OSError):
                break
            if n <= 0:
                break
            written += n
        return written

    def close(self) -> None:
        self.unplug()


class TcpLink:
    """A TCP server on 127.0.0.1 carrying the serial byte stream to one host."""

    def __init__(self, port: int) -> None:
        self._want_port = port
        self._server: socket.socket | None = None
        self._client: socket.socket | None = None
        self.port = 0
        self.plug()

    @property
    def connected(self) -> bool:
        return self._server is not None

    @property
    def url(self) -> str:
        return f"socket://{LOCALHOST}:{self.port}"

    def plug(self) -> None:
        """Listen (again) on the same port; the first plug may pick an ephemeral one."""
        if self._server is not None:
            return
        srv = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        srv.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            srv.bind((LOCALHOST, self.port or self._want_port))
        except OSError:
            srv.close()
            raise
        srv.listen(1)
        srv.setblocking(False)
        self._server = srv
        self.port = srv.getsockname()[1]

    def unplug(self) -> None:
        """Drop the host and stop listening: connections are refused until plug()."""
        self._drop_client()
        if self._server is not None:
            self._server.close()
            self._server = None

    def _drop_client(self) -> None:
        if self._client is not None:
            with contextlib.suppress(OSError):
                self._client.close()
            self._client = None

    def _accept(self) -> None:
        if self._server is None:
            return
        try:
            conn, _ = self._server.accept()
        except (BlockingIOError, OSError):
            return
        conn.setblocking(False)
        conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self._drop_client()  # one host at a time: the newest wins
        self._client = conn

    def fds(self) -> list[int]:
        out = [self._server.fileno()] if self._server is not None else []
        if self._client is not None:
            out.append(self._client.fileno())
        return out

    def read(self) -> bytes:
        self._accept()
        if self._client is None:
            return b""
        chunks = []
        for _ in range(64):
            try:
                data = self._client.recv(_READ_CHUNK)
            except BlockingIOError:
                break
            except OSError:
                self._drop_client()
                break
            if not data:  # the host closed its end
                self._drop_client()
                break
            chunks.append(data)
        return b"".join(chunks)

    def write(self, data: bytes) -> int:
        if self._client is None or not data:
            return 0
        try:
            return self._client.send(data)
        except BlockingIOError:
            return 0
        except OSError:
            self._drop_client()
            return 0

    def close(self) -> None:
        self.unplug()


class _ObserverConn:
    def __init__(self, sock: socket.socket) -> None:
        self.sock = sock
        self.inbuf = b""
        self.outbuf = b""


class ObserverServer:
    """JSON lines on 127.0.0.1: requests in, replies and stream samples out."""

    def __init__(self, port: int = 0) -> None:
        srv = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        srv.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        srv.bind((LOCALHOST, port))
        srv.listen(8)
        srv.setblocking(False)
        self._server = srv
        self.address: tuple[str, int] = (LOCALHOST, srv.getsockname()[1])
        self._conns: dict[int, _ObserverConn] = {}
        self._next_id = 1

    def fds(self) -> list[int]:
        return [self._server.fileno()] + [c.sock.fileno() for c in self._conns.values()]

    def has_output(self) -> bool:
        return any(c.outbuf for c in self._conns.values())

    @property
    def clients(self) -> list[int]:
        return list(self._conns)

    def poll(self) -> list[tuple[int, dict | None]]:
        """Accept new clients and return complete requests as (client id, object).

        A line that is not a JSON object comes back as (client, None)."""
        self._accept_all()
        out: list[tuple[int, dict | None]] = []
        for cid, conn in list(self._conns.items()):
            self._flush(cid, conn)
            if cid in self._conns:
                out.extend((cid, obj) for obj in self._read_lines(cid, conn))
        return out

    def _accept_all(self) -> None:
        for _ in range(16):
            try:
                sock, _ = self._server.accept()
            except (BlockingIOError, OSError):
                return
            sock.setblocking(False)
            self._conns[self._next_id] = _ObserverConn(sock)
            self._next_id += 1

    def _read_lines(self, cid: int, conn: _ObserverConn) -> list[dict | None]:
        try:
            data = conn.sock.recv(_READ_CHUNK * 4)
        except BlockingIOError:
            return []
        except OSError:
            data = b""
        if not data:
            self._drop(cid)
            return []
        conn.inbuf += data
        if len(conn.inbuf) > _MAX_LINE and b"\n" not in conn.inbuf:
            self._drop(cid)
            return []
        *lines, conn.inbuf = conn.inbuf.split(b"\n")
        return [_parse_request(line) for line in lines if line.strip()]

    def send(self, cid: int, obj: dict) -> None:
        """Queue one JSON line for a client; a client that stops reading is dropped."""
        conn = self._conns.get(cid)
        if conn is None:
            return
        conn.outbuf += json.dumps(obj, separators=(",", ":")).encode() + b"\n"
        if len(conn.outbuf) > 8 * 1024 * 1024:
            self._drop(cid)
            return
        self._flush(cid, conn)

    def _flush(self, cid: int, conn: _ObserverConn) -> None:
        while conn.outbuf:
            try:
                n = conn.sock.send(conn.outbuf)
            except BlockingIOError:
                return
            except OSError:
                self._drop(cid)
                return
            conn.outbuf = conn.outbuf[n:]

    def _drop(self, cid: int) -> None:
        conn = self._conns.pop(cid, None)
        if conn is not None:
            with contextlib.suppress(OSError):
                conn.sock.close()

    def close(self) -> None:
        for cid in list(self._conns):
            conn = self._conns[cid]
            self._flush(cid, conn)
            self._drop(cid)
        self._server.close()


def _parse_request(line: bytes) -> dict | None:
    try:
        obj = json.loads(line)
    except (ValueError, UnicodeDecodeError):
        return None
    return obj if isinstance(obj, dict) else None


class Bottom:
    """Every link of one emulator: optional pty, optional TCP, and the observer."""

    def __init__(self, *, pty_symlink: str | None, use_pty: bool, tcp_port: int | None,
                 observer_port: int = 0) -> None:
        self.pty: PtyLink | None = None
        self.tcp: TcpLink | None = None
        self.observer: ObserverServer | None = None
        try:
            self.pty = PtyLink(pty_symlink) if use_pty else None
            self.tcp = TcpLink(tcp_port) if tcp_port is not None else None
            self.observer = ObserverServer(observer_port)
        except BaseException:
            self.close()
            raise

    def _links(self) -> list[PtyLink | TcpLink]:
        return [x for x in (self.pty, self.tcp) if x is not None]

    @property
    def plugged(self) -> bool:
        return all(x.connected for x in self._links())

    def read_host(self) -> bytes:
        return b"".join(x.read() for x in self._links())

    def write_host(self, data: bytes) -> None:
        for link in self._links():
            link.write(data)

    def unplug(self) -> None:
        for link in self._links():
            link.unplug()

    def plug(self) -> None:
        for link in self._links():
            link.plug()

    def readable(self) -> bool:
        """True if a link or observer socket has something to read (or to accept) now,
        or the observer has output still queued; cheap enough to call every chunk."""
        if self.observer is not None and self.observer.has_output():
            return True
        fds = [fd for x in self._links() for fd in x.fds()]
        if self.observer is not None:
            fds += self.observer.fds()
        try:
            r, _, _ = select.select(fds, [], [], 0)
        except (InterruptedError, ValueError, OSError):
            return True
        return bool(r)

    def wait(self, timeout: float) -> None:
        """Sleep up to ``timeout`` seconds, waking early when any link or client is readable."""
        fds = [fd for x in self._links() for fd in x.fds()]
        if self.observer is not None:
            fds += self.observer.fds()
        timeout = max(0.0, timeout)
        if not fds:
            select.select([], [], [], timeout)
            return
        with contextlib.suppress(InterruptedError, ValueError, OSError):
            select.select(fds, [], [], timeout)

    def close(self) -> None:
        for x in (self.pty, self.tcp, self.observer):
            if x is not None:
                with contextlib.suppress(OSError):
                    x.close()


class LineClient:
    """Blocking JSON-lines client for the observer channel (used by ObserverClient)."""

    def __init__(self, address: tuple[str, int], timeout: float = 10.0) -> None:
        self._sock = socket.create_connection(address, timeout=timeout)
        self._buf = b""

    def send(self, obj: dict) -> None:
        self._sock.sendall(json.dumps(obj, separators=(",", ":")).encode() + b"\n")

    def recv(self, timeout: float | None) -> dict | None:
        """Next JSON object, or None on timeout. Raises ConnectionError when closed."""
        self._sock.settimeout(timeout)
        while b"\n" not in self._buf:
            try:
                data = self._sock.recv(_READ_CHUNK * 4)
            except TimeoutError:
                return None
            if not data:
                raise ConnectionError("the emulator closed the observer connection")
            self._buf += data
        line, self._buf = self._buf.split(b"\n", 1)
        obj = _parse_request(line)
        if obj is None:
            raise ConnectionError("the emulator sent a line that is not a JSON object")
        return obj

    def close(self) -> None:
        with contextlib.suppress(OSError):
            self._sock.close()
