"""Helpers shared by the process-level tests: free loopback ports, the CMU clip folder and the
vendors' protocol material (../shared/protocols, KINESPEC_PROTOCOLS_DIR)."""
import os
import select
import selectors
import signal
import socket
import subprocess
import time

CMU = os.environ.get("KINESPEC_CMU_DIR",
                     os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "shared", "cmu"))
PROTOCOLS = os.environ.get("KINESPEC_PROTOCOLS_DIR",
                           os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "shared",
                                        "protocols"))


def free_port(kind=socket.SOCK_DGRAM):
    """A port on 127.0.0.1 that was free a moment ago (bind to 0, read it, close)."""
    s = socket.socket(socket.AF_INET, kind)
    s.bind(("127.0.0.1", 0))
    p = s.getsockname()[1]
    s.close()
    return p


def _holds_bytes(reader):
    """Whether the BufferedReader `reader` already holds bytes read from its pipe (which select()
    cannot see), or can read some now, without blocking."""
    fd = reader.fileno()
    blocking = os.get_blocking(fd)
    os.set_blocking(fd, False)
    try:
        return bool(reader.peek(1))
    except BlockingIOError:
        return False
    finally:
        os.set_blocking(fd, blocking)


def wait_for_line(stream, text, timeout):
    """Reads lines from a process's pipe until one contains `text`, or `timeout` seconds pass, or
    the pipe closes. Returns the lines read if it came, else None. Read a line at a time from the
    pipe's byte buffer, so lines that came together are all seen, and what is left there stays
    for the pipe's next read (readline, communicate)."""
    reader = getattr(stream, "buffer", stream)
    as_text = reader is not stream
    sel = selectors.DefaultSelector()
    sel.register(reader, selectors.EVENT_READ)
    end = time.monotonic() + timeout
    seen = []
    while time.monotonic() < end:
        if not _holds_bytes(reader) and not sel.select(timeout=max(0.0, end - time.monotonic())):
            continue
        line = reader.readline()
        if not line:
            break
        seen.append(line.decode(errors="replace") if as_text else line)
        if text in seen[-1]:
            return seen
    return None


class PipeLines:
    """The lines of a process's pipe as they come, read from its file descriptor (so that no line
    waits unseen in Python's buffer while select() says there is nothing). Use it instead of the
    pipe's own reads, communicate() included."""

    def __init__(self, stream):
        self.fd, self.buf, self.lines, self.closed = stream.fileno(), b"", [], False

    def wait(self, done, timeout):
        """Reads until done(lines) is true, `timeout` s pass or the pipe closes; whether done."""
        end = time.monotonic() + timeout
        while not done(self.lines):
            left = end - time.monotonic()
            if left <= 0 or self.closed:
                return False
            if not select.select([self.fd], [], [], left)[0]:
                continue
            chunk = os.read(self.fd, 65536)
            self.closed = not chunk
            *whole, self.buf = (self.buf + chunk).split(b"\n")
            self.lines += [l.decode(errors="replace") for l in whole]
        return True

    def rest(self, timeout=10):
        """Every line, once the pipe has closed (within `timeout` s)."""
        self.wait(lambda _: False, timeout)
        return self.lines


def cpu_seconds(pid):
    """User + system CPU seconds of a process so far (/proc/PID/stat)."""
    with open(f"/proc/{pid}/stat") as f:
        fields = f.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def wait_until(condition, timeout, step=0.05):
    """Calls `condition` every `step` s until it returns true or `timeout` s pass; whether it did."""
    end = time.monotonic() + timeout
    while True:
        if condition():
            return True
        if time.monotonic() >= end:
            return False
        time.sleep(step)


def interrupt(p, timeout=10):
    """SIGINT (a tool's clean stop), then its output; killed if it has not ended in `timeout`."""
    if p.poll() is None:
        p.send_signal(signal.SIGINT)
    try:
        return p.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        p.kill()
        return p.communicate()


class WebSocketClient:
    """A WebSocket client by RFC 6455, by hand (Debian's python3 has no client library): text
    frames out masked, as a client must; the server's frames read unmasked. `status` is the
    upgrade's HTTP status (101 when it opened; else the socket is closed and `body` says why)."""

    def __init__(self, port, path="/ws", origin=None, timeout=10):
        import base64
        self.s = socket.create_connection(("127.0.0.1", port), timeout=timeout)
        key = base64.b64encode(os.urandom(16)).decode()
        extra = f"Origin: {origin}\r\n" if origin else ""
        self.s.sendall((f"GET {path} HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nUpgrade: websocket\r\n"
                        f"Connection: Upgrade\r\nSec-WebSocket-Key: {key}\r\nSec-WebSocket-Version: 13\r\n"
                        f"{extra}\r\n").encode())
        data = b""
        while b"\r\n\r\n" not in data:
            chunk = self.s.recv(65536)
            if not chunk:
                break
            data += chunk
        head, _, self.buf = data.partition(b"\r\n\r\n")
        self.status = int(head.split(b" ")[1]) if head else 0
        self.body = self.buf
        if self.status != 101:
            try:
                while chunk := self.s.recv(65536):
                    self.body += chunk
            except OSError:
                pass
            self.s.close()

    def send(self, text):
        import struct
        payload = text.encode() if isinstance(text, str) else text
        mask = os.urandom(4)
        n = len(payload)
        head = bytes([0x81]) + (bytes([0x80 | n]) if n < 126 else bytes([0xFE]) + struct.pack(">H", n))
        self.s.sendall(head + mask + bytes(b ^ mask[i % 4] for i, b in enumerate(payload)))

    def recv(self, timeout=10):
        """The next text message (str), or None if none came in `timeout` s or the server closed."""
        import struct
        end = time.monotonic() + timeout

        def need(n):
            while len(self.buf) < n:
                left = end - time.monotonic()
                if left <= 0:
                    return False
                self.s.settimeout(left)
                try:
                    chunk = self.s.recv(65536)
                except socket.timeout:
                    return False
                if not chunk:
                    return False
                self.buf += chunk
            return True
        while True:
            if not need(2):
                return None
            opcode, n, at = self.buf[0] & 0x0F, self.buf[1] & 0x7F, 2
            if n == 126:
                if not need(4):
                    return None
                n, at = struct.unpack(">H", self.buf[2:4])[0], 4
            elif n == 127:
                if not need(10):
                    return None
                n, at = struct.unpack(">Q", self.buf[2:10])[0], 10
            if not need(at + n):
                return None
            payload, self.buf = self.buf[at:at + n], self.buf[at + n:]
            if opcode == 8:
                return None
            if opcode == 1:
                return payload.decode()

    def close(self):
        self.s.close()
