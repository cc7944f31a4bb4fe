"""Reads and writes .kspec recordings independently of the C++ code, for the tests. Version 2:
header KSPECRC2, records of marker | u32 LE length | u32 LE CRC-32C(length + payload) | payload
(a RecordEntry). Version 1: header KSPECRC1, records of varint length | RecordEntry. Needs the
generated module kinespec_pb2 on sys.path for read()."""
import struct

MAGIC_V1 = b"KSPECRC1"
MAGIC_V2 = b"KSPECRC2"
MARKER = b"\xe5kR\x1d"


def _crc_table():
    table = []
    for i in range(256):
        c = i
        for _ in range(8):
            c = (c >> 1) ^ 0x82F63B78 if c & 1 else c >> 1
        table.append(c)
    return table


_TABLE = _crc_table()


def crc32c(data, crc=0):
    crc ^= 0xFFFFFFFF
    for b in data:
        crc = (crc >> 8) ^ _TABLE[(crc ^ b) & 0xFF]
    return crc ^ 0xFFFFFFFF


def records(data):
    """Version 2: [(start, end, payload)] of the records from the header on, stopping at the first
    one that is not whole (marker, length, checksum); and that offset or None."""
    assert data[:8] == MAGIC_V2
    pos, out = 8, []
    while pos < len(data):
        if len(data) - pos < 12 or data[pos:pos + 4] != MARKER:
            return out, pos
        (length,) = struct.unpack_from("<I", data, pos + 4)
        (crc,) = struct.unpack_from("<I", data, pos + 8)
        payload = data[pos + 12:pos + 12 + length]
        if len(payload) != length or crc32c(data[pos + 4:pos + 8] + payload) != crc:
            return out, pos
        out.append((pos, pos + 12 + length, payload))
        pos += 12 + length
    return out, None


def _varint(data, pos):
    """(value, position after it) of the base-128 varint at data[pos]."""
    shift, value = 0, 0
    while True:
        if pos >= len(data):
            return None, pos
        b = data[pos]
        pos += 1
        value |= (b & 0x7F) << shift
        shift += 7
        if not b & 0x80:
            return value, pos


def envelope_bytes(payload):
    """The Envelope bytes inside a RecordEntry payload, as received (field 2), without parsing."""
    pos = 0
    while pos < len(payload):
        tag, pos = _varint(payload, pos)
        if tag == (2 << 3) | 2:
            n, pos = _varint(payload, pos)
            return payload[pos:pos + n]
        _, pos = _varint(payload, pos)  # field 1, receive_time_ns (varint)
    return None


def read(path):
    """Returns (entries, tail) where tail is None for a clean end or the byte offset of the first
    record that is not whole."""
    import kinespec_pb2 as pb
    with open(path, "rb") as fh:
        data = fh.read()
    if data[:8] == MAGIC_V2:
        recs, tail = records(data)
        out = []
        for _, _, payload in recs:
            e = pb.RecordEntry()
            e.ParseFromString(payload)
            out.append(e)
        return out, tail
    assert data[:8] == MAGIC_V1, path
    pos, out = 8, []
    while pos < len(data):
        start = pos
        length, pos = _varint(data, pos)
        if length is None or pos + length > len(data):
            return out, start
        e = pb.RecordEntry()
        e.ParseFromString(data[pos:pos + length])
        out.append(e)
        pos += length
    return out, None


def varint(n):
    """n as a base-128 varint."""
    out = bytearray()
    while True:
        out.append((n & 0x7F) | (0x80 if n > 0x7F else 0))
        n >>= 7
        if not n:
            return bytes(out)


def record_v2(receive_time_ns, envelope):
    """One version-2 record holding `envelope` (bytes) received at receive_time_ns."""
    payload = b"\x08" + varint(receive_time_ns) + b"\x12" + varint(len(envelope)) + envelope
    length = struct.pack("<I", len(payload))
    return MARKER + length + struct.pack("<I", crc32c(length + payload)) + payload


def write_v1(path, entries):
    """Writes entries as a version-1 recording (the format before checksums)."""
    with open(path, "wb") as fh:
        fh.write(MAGIC_V1)
        for e in entries:
            b = e.SerializeToString()
            n = len(b)
            while True:
                byte = n & 0x7F
                n >>= 7
                fh.write(bytes([byte | (0x80 if n else 0)]))
                if not n:
                    break
            fh.write(b)
