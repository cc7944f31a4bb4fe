"""Helpers shared by the process-level tests: free loopback ports and the CMU clip folder."""
import os
import socket

CMU = os.environ.get("KINESPEC_CMU_DIR",
                     os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "shared", "cmu"))


def free_port(kind=socket.SOCK_DGRAM):
    """A port on 127.0.0.1 that was free a moment ago (bind to 0, read it, close)."""
    s = socket.socket(socket.AF_INET, kind)
    s.bind(("127.0.0.1", 0))
    p = s.getsockname()[1]
    s.close()
    return p
