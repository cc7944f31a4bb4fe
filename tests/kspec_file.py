"""Reads .kspec recordings independently of the C++ reader (magic, varint length, RecordEntry),
for the tests. Needs the generated module kinespec_pb2 on sys.path."""
import kinespec_pb2 as pb

MAGIC = b"KSPECRC1"


def read(path):
    """Returns (entries, tail) where tail is None for a clean end or the byte offset of a torn
    record."""
    with open(path, "rb") as fh:
        data = fh.read()
    assert data[:8] == MAGIC, path
    pos, out = 8, []
    while pos < len(data):
        start, shift, length = pos, 0, 0
        while True:
            if pos >= len(data):
                return out, start
            b = data[pos]
            pos += 1
            length |= (b & 0x7F) << shift
            shift += 7
            if not b & 0x80:
                break
        if pos + length > len(data):
            return out, start
        e = pb.RecordEntry()
        e.ParseFromString(data[pos:pos + length])
        out.append(e)
        pos += length
    return out, None
