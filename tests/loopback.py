"""Helpers shared by the process-level tests: free loopback ports, the CMU clip folder and the
vendors' protocol material (../shared/protocols, KINESPEC_PROTOCOLS_DIR)."""
import os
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


def wait_for_line(stream, text, timeout):
    """Reads lines from a process's pipe (text mode) until one contains `text`, or `timeout`
    seconds pass, or the pipe closes. Returns the lines read if it came, else None."""
    sel = selectors.DefaultSelector()
    sel.register(stream, selectors.EVENT_READ)
    end = time.monotonic() + timeout
    seen = []
    while time.monotonic() < end:
        if not sel.select(timeout=max(0.0, end - time.monotonic())):
            continue
        line = stream.readline()
        if not line:
            break
        seen.append(line)
        if text in line:
            return seen
    return None


def interrupt(p, timeout=10):
    """SIGINT (a tool's clean stop), then its output; killed if it has not ended in `timeout`."""
    if p.poll() is None:
        p.send_signal(signal.SIGINT)
    try:
        return p.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        p.kill()
        return p.communicate()
