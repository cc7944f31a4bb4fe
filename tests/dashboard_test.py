#!/usr/bin/python3
"""The rehearsal room in a real browser and over OSC, real processes on loopback: node +
replay of replay_data/ + `kinespec dashboard`, the page opened in Debian's headless Chromium
(tests/browser/dashboard_check.js, puppeteer-core over the DevTools protocol). From the DOM:
every replayed performer appears with its label, its trace grows, the node's status shows,
the page reconnects by itself when the dashboard restarts, and ended streams are greyed out. A
screenshot is saved in the build directory. OSC: a receiver written here from the OSC 1.0
specification (not liblo) gets one bundle per update whose values equal the ZeroMQ ones.

usage: /usr/bin/python3 tests/dashboard_test.py KINESPEC SCREENSHOT.png
"""
import json
import os
import shutil
import socket
import struct
import subprocess
import sys
import threading
import time
import unittest

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from loopback import cpu_seconds, free_port, interrupt, wait_for_line, wait_until  # noqa: E402

KINESPEC = None
SHOT = None
HERE = os.path.dirname(os.path.abspath(__file__))
REHEARSAL = os.path.join(HERE, "..", "replay_data", "rehearsal.kspec")
BROWSER_DIR = os.path.join(HERE, "browser")
DANCES = {"modern", "indian", "salsa", "charleston"}


def start(*args):
    return subprocess.Popen([KINESPEC, *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def start_node(*extra):
    udp = free_port(socket.SOCK_DGRAM)
    pub = f"tcp://127.0.0.1:{free_port(socket.SOCK_STREAM)}"
    p = start("node", "--udp", f"127.0.0.1:{udp}", "--pub", pub, "--print-endpoints", *extra)
    lines = [p.stdout.readline() for _ in range(2)]
    assert any(l.startswith("pub ") for l in lines), lines
    return p, udp, pub


def start_dashboard(*args):
    p = start("dashboard", *args)
    line = p.stdout.readline()
    return p, line


def osc_string(b, i):
    end = b.index(b"\0", i)
    s = b[i:end].decode()
    return s, (end + 4) & ~3


def osc_message(b):
    address, i = osc_string(b, 0)
    tags, i = osc_string(b, i)
    args = []
    for t in tags[1:]:
        if t == "f":
            args.append(struct.unpack(">f", b[i:i + 4])[0]); i += 4
        elif t == "i":
            args.append(struct.unpack(">i", b[i:i + 4])[0]); i += 4
        elif t == "s":
            s, i = osc_string(b, i); args.append(s)
        else:
            raise AssertionError(f"unexpected OSC type tag {t}")
    return address, args


def osc_bundle(b):
    assert b.startswith(b"#bundle\0"), b[:16]
    i = 16  # "#bundle\0" + 8-byte timetag
    out = []
    while i < len(b):
        n = struct.unpack(">i", b[i:i + 4])[0]
        out.append(osc_message(b[i + 4:i + 4 + n]))
        i += 4 + n
    return out


class Dashboard(unittest.TestCase):
    def test_page_in_a_real_browser(self):
        if not shutil.which("node") or not os.path.isdir(os.path.join(BROWSER_DIR, "node_modules")):
            self.fail("node and tests/browser/node_modules are needed (scripts/setup.sh installs them)")
        node, udp, pub = start_node("--stream-timeout-s", "1")
        port = free_port(socket.SOCK_STREAM)
        dash, line = start_dashboard("--node", pub, "--http", f"127.0.0.1:{port}")
        self.assertEqual(line.strip(), f"dashboard http://127.0.0.1:{port}/")
        replay = start("replay", REHEARSAL, "--udp", f"127.0.0.1:{udp}", "--loop", "--quiet")
        env = dict(os.environ, WATCH_S="40", PERFORMERS="3")  # (at most: it ends once every stream has)
        check = subprocess.Popen(["node", "dashboard_check.js", f"http://127.0.0.1:{port}/", SHOT, "20"],
                                 cwd=BROWSER_DIR, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
        try:
            # the page is loaded, read twice and photographed when the script says PHASE1
            wait_for_line(check.stderr, "PHASE1", 90)
            interrupt(dash)  # the dashboard restarts on the same port
            self.assertIsNotNone(wait_for_line(check.stderr, "STATE reconnecting", 20), "the page saw no drop")
            dash, _ = start_dashboard("--node", pub, "--http", f"127.0.0.1:{port}")
            self.assertIsNotNone(wait_for_line(check.stderr, "STATE live", 20), "the page did not reconnect")
            interrupt(replay)  # the performers stop: after 1 s their streams end (the script's end)
            out, err = check.communicate(timeout=60)
        finally:
            for p in (replay, dash, node):
                interrupt(p)
        self.assertEqual(check.returncode, 0, err)
        r = json.loads(out)
        print("\nbrowser saw:", json.dumps(r["first"]), "\nstates:", r["states"], file=sys.stderr)
        # the only errors: the browser's own reports of reconnection attempts while the
        # dashboard was down
        others = [e for e in r["errors"] if "ERR_CONNECTION_REFUSED" not in e]
        self.assertEqual(others, [])
        self.assertLessEqual(len(r["errors"]), 5)
        first = {p["id"]: p for p in r["first"]["performers"]}
        second = {p["id"]: p for p in r["second"]["performers"]}
        self.assertEqual(set(first), {"boxer_b", "dancer_a", "walker_c"})
        self.assertEqual(first["boxer_b"]["label"], "punch")
        self.assertEqual(first["walker_c"]["label"], "walk")
        self.assertIn(first["dancer_a"]["label"], DANCES)
        for pid in first:
            self.assertGreater(second[pid]["samples"], first[pid]["samples"] + 10, pid)  # ~10 a second
            self.assertFalse(first[pid]["ended"])
        self.assertEqual(r["first"]["conn"], "live")
        self.assertGreaterEqual(r["second"]["status_rows"], 5)
        self.assertRegex(r["second"]["status_text"], r"modelcmu_default:[0-9a-f]{16}")  # the node's model
        self.assertTrue(r["first"]["plane_canvas"])
        self.assertFalse(r["first"]["teach_shown"])
        # the category names in the plane: all there, inside the plot (run's centroid sits at
        # its right edge: its name was cut off), none on another
        names = r["names"]
        self.assertEqual(len(names), 7, names)
        for a in names:
            self.assertGreaterEqual(a["x0"], r["plot"]["left"] - 0.5, (a, r["plot"]))
            self.assertLessEqual(a["x0"] + a["w"], r["plot"]["right"] + 0.5, (a, r["plot"]))
        for i, a in enumerate(names):
            for b in names[i + 1:]:
                overlap_x = a["x0"] < b["x0"] + b["w"] and b["x0"] < a["x0"] + a["w"]
                self.assertFalse(overlap_x and abs(a["y"] - b["y"]) < 0.99 * a["h"], (a, b))
        # unknown is sure of nothing: no "confidence" on its card
        self.assertEqual(r["unknown_text"], "like none of the model's movements")
        # the page handles every documented message (dashboard/protocol.md) without an error
        d = r["documented"]
        self.assertEqual(d["handled"], ["hello", "tick", "teach", "categories"])
        self.assertEqual(d["anna_label"], "walk")
        self.assertIn("kept an example of walk on anna", d["teach_msg"])
        self.assertEqual(d["categories"], ["bow"])
        self.assertIn("reconnecting", r["states"])
        self.assertEqual(r["states"][-1], "live")
        last = r["last"]["performers"]
        self.assertTrue(last and all(p["ended"] for p in last), last)
        self.assertGreater(os.path.getsize(SHOT), 10000)

    def test_osc_values_equal_zeromq(self):
        node, udp, pub = start_node()
        rx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        rx.bind(("127.0.0.1", 0))
        rx.settimeout(0.2)
        osc_port = rx.getsockname()[1]
        dash, line = start_dashboard("--node", pub, "--no-http", "--osc", f"127.0.0.1:{osc_port}", "--osc-hz", "0")
        self.assertEqual(line.strip(), f"osc 127.0.0.1:{osc_port}")
        sub = start("subscribe", pub, "--json")
        bundles = []
        stop = threading.Event()

        def receive():
            while not stop.is_set():
                try:
                    bundles.append(osc_bundle(rx.recv(65536)))
                except socket.timeout:
                    pass
        t = threading.Thread(target=receive)
        t.start()
        for p, what in ((sub, "the subscriber"), (dash, "the dashboard")):
            self.assertIsNotNone(wait_for_line(p.stderr, "receiving from", 10), f"{what} never connected")
        r = subprocess.run([KINESPEC, "replay", REHEARSAL, "--udp", f"127.0.0.1:{udp}", "--speed", "4", "--quiet"],
                           capture_output=True, text=True, timeout=60)
        self.assertEqual(r.returncode, 0, r.stderr)
        interrupt(node)  # (what the node has received is analysed before it stops)
        ended = lambda: {b[0][0].split("/")[2] for b in list(bundles) if b[0][0].endswith("/ended")}
        wait_until(lambda: len(ended()) == 3, 10)  # every stream's end, over OSC
        stop.set()
        t.join()
        interrupt(dash)
        zout, _ = interrupt(sub)
        zmq_updates = {}
        for l in zout.splitlines():
            u = json.loads(l)
            zmq_updates.setdefault(u["stream_id"], []).append(u)
        osc = {}
        for b in bundles:
            stream = b[0][0].split("/")[2]
            osc.setdefault(stream, []).append(b)
        self.assertEqual(set(osc), {"boxer_b", "dancer_a", "walker_c"})
        # the comparison below runs over what the subscriber got: it must have got them all
        self.assertEqual(set(zmq_updates), set(osc))
        self.assertTrue(all(len(zs) > 100 for zs in zmq_updates.values()), {k: len(v) for k, v in zmq_updates.items()})
        f32 = lambda x: struct.unpack(">f", struct.pack(">f", x))[0]
        for sid, zs in zmq_updates.items():
            os_ = osc[sid]
            self.assertEqual(len(os_), len(zs), sid)  # one bundle per update (ended included)
            for z, b in zip(zs, os_):
                if z["ended"]:
                    self.assertEqual(b, [(f"/kinespec/{sid}/ended", [z["end_reason"]])])
                    continue
                (fa, fv), (la, lv) = b
                self.assertEqual((fa, la), (f"/kinespec/{sid}/features", f"/kinespec/{sid}/label"))
                want = [f32(z["q1"]) if z["q1"] is not None else float("-inf"),
                        f32(z["qc"]) if z["qc"] is not None else float("-inf"), f32(z["window_fill"])]
                self.assertEqual(fv, want)
                self.assertEqual(lv, [z["label"], f32(z["confidence"]), z["runner_up"]])
        print("\nOSC bundles checked:", {k: len(v) for k, v in osc.items()}, file=sys.stderr)

    def test_osc_thinning(self):
        node, udp, pub = start_node()
        rx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        rx.bind(("127.0.0.1", 0))
        rx.settimeout(0.5)
        dash, _ = start_dashboard("--node", pub, "--no-http", "--osc", f"127.0.0.1:{rx.getsockname()[1]}",
                                  "--osc-hz", "10")
        self.assertIsNotNone(wait_for_line(dash.stderr, "receiving from", 10), "the dashboard never connected")
        replay = start("replay", REHEARSAL, "--udp", f"127.0.0.1:{udp}", "--quiet")
        n = 0
        t0 = time.monotonic()
        while time.monotonic() - t0 < 5:
            try:
                b = osc_bundle(rx.recv(65536))
                n += b[0][0].endswith("/features")
            except socket.timeout:
                pass
        for p in (replay, dash, node):
            interrupt(p)
        # 3 performers x 10 Hz x 5 s = 150 at most (60 Hz each unthinned: 900)
        self.assertGreater(n, 100)
        self.assertLessEqual(n, 160)

    def test_mistakes(self):
        r = subprocess.run([KINESPEC, "dashboard", "--no-http"], capture_output=True, text=True, timeout=30)
        self.assertEqual(r.returncode, 2)
        self.assertIn("nothing to do", r.stderr)
        r = subprocess.run([KINESPEC, "dashboard", "--osc", "localhost", "--no-http"], capture_output=True,
                           text=True, timeout=30)
        self.assertEqual(r.returncode, 2)
        self.assertIn("is not HOST:PORT", r.stderr)
        r = subprocess.run([KINESPEC, "dashboard", "--node", "127.0.0.1:45455", "--duration", "0.1"],
                           capture_output=True, text=True, timeout=30)
        self.assertEqual(r.returncode, 2)
        self.assertIn("tcp://HOST:PORT", r.stderr)


def http_exchange(port, request, timeout=10):
    """Sends `request` (bytes) to 127.0.0.1:port and returns (status code, headers, body): the
    body up to the connection's close, or nothing after a 101 or a HEAD (no body follows)."""
    with socket.create_connection(("127.0.0.1", port), timeout=timeout) as c:
        c.sendall(request)
        data = b""
        while b"\r\n\r\n" not in data:
            chunk = c.recv(65536)
            if not chunk:
                break
            data += chunk
        head, _, body = data.partition(b"\r\n\r\n")
        lines = head.decode("latin-1").split("\r\n")
        code = int(lines[0].split()[1])
        headers = {k.strip().lower(): v.strip() for k, v in (l.split(":", 1) for l in lines[1:] if ":" in l)}
        if code != 101 and not request.startswith(b"HEAD"):
            want = int(headers.get("content-length", "0"))
            while len(body) < want:
                chunk = c.recv(65536)
                if not chunk:
                    break
                body += chunk
        return code, headers, body


def upgrade(port, host, origin=None):
    extra = f"Origin: {origin}\r\n" if origin else ""
    return (f"GET /ws HTTP/1.1\r\nHost: {host}\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
            f"Sec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\nSec-WebSocket-Version: 13\r\n{extra}\r\n").encode()


def ws_messages(port, count, timeout=20):
    """Opens the dashboard's WebSocket (RFC 6455 by hand: server frames are unmasked) and returns
    its first `count` text messages, parsed."""
    out = []
    with socket.create_connection(("127.0.0.1", port), timeout=timeout) as c:
        c.sendall(upgrade(port, f"127.0.0.1:{port}"))
        data = b""
        while b"\r\n\r\n" not in data:
            data += c.recv(65536)
        head, _, data = data.partition(b"\r\n\r\n")
        assert head.startswith(b"HTTP/1.1 101"), head

        def need(n):
            nonlocal data
            while len(data) < n:
                chunk = c.recv(65536)
                assert chunk, "the dashboard closed the WebSocket"
                data += chunk
        while len(out) < count:
            need(2)
            opcode, n = data[0] & 0x0F, data[1] & 0x7F
            at = 2
            if n == 126:
                need(4)
                n, at = struct.unpack(">H", data[2:4])[0], 4
            elif n == 127:
                need(10)
                n, at = struct.unpack(">Q", data[2:10])[0], 10
            need(at + n)
            payload, data = data[at:at + n], data[at + n:]
            if opcode == 1:  # text (the dashboard sends each message in one frame)
                out.append(json.loads(payload))
    return out


def documented_messages():
    """The example of each message type in dashboard/protocol.md, by type."""
    with open(os.path.join(HERE, "..", "dashboard", "protocol.md")) as f:
        text = f.read()
    blocks = text.split("```json")[1:]
    docs = [json.loads(b.split("```")[0]) for b in blocks]
    return {d["type"]: d for d in docs if "ok" in d or d["type"] != "teach"}  # (server to page)


def key_tree(v):
    """The keys of a JSON value, nested: objects by key, arrays by their first element; for a
    map keyed by stream id (samples, drops) the shape of its values."""
    if isinstance(v, dict):
        return {k: key_tree(x) for k, x in v.items()}
    if isinstance(v, list) and v and isinstance(v[0], dict):
        return [key_tree(v[0])]
    return None


class Protocol(unittest.TestCase):
    """The browser protocol as dashboard/protocol.md documents it: the hello and the ticks the
    dashboard sends have exactly the keys of the documented examples, nested objects too."""

    def test_messages_have_the_documented_keys(self):
        node, udp, pub = start_node()
        dash, line = start_dashboard("--node", pub, "--http", "127.0.0.1:0")
        port = int(line.strip().rsplit(":", 1)[1].rstrip("/"))
        replay = start("replay", REHEARSAL, "--udp", f"127.0.0.1:{udp}", "--loop", "--quiet")
        try:
            msgs = ws_messages(port, 40)
        finally:
            for p in (replay, dash, node):
                interrupt(p)
        docs = documented_messages()
        hello = msgs[0]
        self.assertEqual(hello["type"], "hello")
        ticks = [m for m in msgs if m["type"] == "tick"]
        with_all = [m for m in ticks if m["performers"] and m["status"] and m["samples"]]
        self.assertTrue(with_all, "no tick with performers, samples and a status in 40 messages")
        tick = with_all[-1]
        doc_tick = docs["tick"]
        self.assertEqual(set(tick), set(doc_tick))
        self.assertEqual(key_tree(tick["performers"][0]), key_tree(doc_tick["performers"][0]))
        self.assertEqual(set(tick["status"]) - {"recording"}, set(doc_tick["status"]))
        self.assertTrue(all(len(s) == 3 for v in tick["samples"].values() for s in v))
        self.assertEqual(set(hello), set(docs["hello"]))
        self.assertEqual(set(hello["categories"][0]), set(docs["hello"]["categories"][0]))
        if hello["performers"]:
            self.assertEqual(set(hello["performers"][0]), set(docs["hello"]["performers"][0]))


class Doors(unittest.TestCase):
    """The dashboard's doors, with raw HTTP on loopback: a page of another origin (or asking by
    another name: DNS rebinding) is refused the live data (403, counted), its own and
    --allow-origin ones are not; browsers over --max-clients get 503; HEAD says GET's length;
    oversized request headers get 431. Before, any page could read every performer's label."""

    def test_origin_host_cap_head_and_header_limit(self):
        node, _, pub = start_node()
        dash, line = start_dashboard("--node", pub, "--http", "127.0.0.1:0", "--allow-origin",
                                     "http://studio.example:9000", "--max-clients", "2")
        try:
            self.assertTrue(line.startswith("dashboard http://"), line)
            port = int(line.strip().rstrip("/").rsplit(":", 1)[1])
            own = f"127.0.0.1:{port}"
            code, _, body = http_exchange(port, upgrade(port, own, "http://evil.example"))
            self.assertEqual(code, 403)
            self.assertIn(b"Origin", body)
            code, _, _ = http_exchange(port, upgrade(port, f"evil.example:{port}", f"http://evil.example:{port}"))
            self.assertEqual(code, 403)  # a rebound name: its own origin, but not our Host
            keep = []
            for origin in (f"http://{own}", "http://studio.example:9000"):
                c = socket.create_connection(("127.0.0.1", port), timeout=10)
                c.sendall(upgrade(port, own, origin))
                self.assertIn(b" 101 ", c.recv(4096).split(b"\r\n")[0] + b" ")
                keep.append(c)
            code, _, body = http_exchange(port, upgrade(port, f"localhost:{port}", f"http://localhost:{port}"))
            self.assertEqual(code, 503, body)  # the third client
            for c in keep:
                c.close()
            _, headers, body = http_exchange(port, f"GET / HTTP/1.1\r\nHost: {own}\r\nConnection: close\r\n\r\n".encode())
            self.assertGreater(len(body), 100)
            code, hh, _ = http_exchange(port, f"HEAD / HTTP/1.1\r\nHost: {own}\r\nConnection: close\r\n\r\n".encode())
            self.assertEqual(code, 200)
            self.assertEqual(int(hh["content-length"]), len(body))
            code, _, _ = http_exchange(port, (f"GET / HTTP/1.1\r\nHost: {own}\r\nX-Big: " + "a" * 20000 + "\r\n\r\n").encode())
            self.assertEqual(code, 431)
        finally:
            _, derr = interrupt(dash)
            interrupt(node)

    @unittest.skipIf(os.environ.get("KINESPEC_SANITIZED"),
                     "out of descriptors the sanitizers' runtime cannot check memory (its "
                     "IsAccessibleMemoryRange needs a pipe): UBSan then reports a live object's "
                     "vptr as invalid")
    def test_out_of_descriptors_does_not_spin_and_big_messages_close(self):
        """With 40 descriptors and 60 connections held open the dashboard cannot accept; it must
        wait, not spin (CPU over 2 s), and serve again once they close. A page message over
        4 KiB closes that client only."""
        node, _, pub = start_node()
        p = subprocess.Popen(["prlimit", "--nofile=40:40", KINESPEC, "dashboard", "--node", pub, "--http",
                              "127.0.0.1:0"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        held = []
        try:
            line = p.stdout.readline()
            port = int(line.strip().rstrip("/").rsplit(":", 1)[1])
            for _ in range(60):
                held.append(socket.create_connection(("127.0.0.1", port), timeout=5))
            time.sleep(0.5)  # (the accepts fail from here on)
            c0, t0 = cpu_seconds(p.pid), time.monotonic()
            time.sleep(2.0)  # (a CPU share is measured over a time)
            share = (cpu_seconds(p.pid) - c0) / (time.monotonic() - t0)
            self.assertLess(share, 0.2, "the accept loop spins")
            for c in held:
                c.close()
            held.clear()
            deadline, code = time.monotonic() + 10, None
            while time.monotonic() < deadline and code != 200:
                try:
                    code, _, _ = http_exchange(port, f"GET / HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nConnection: close\r\n\r\n".encode(), timeout=2)
                except OSError:
                    time.sleep(0.2)
            self.assertEqual(code, 200)
            c = socket.create_connection(("127.0.0.1", port), timeout=10)
            c.sendall(upgrade(port, f"127.0.0.1:{port}", f"http://127.0.0.1:{port}"))
            self.assertIn(b" 101 ", c.recv(4096))
            payload = b"x" * (1 << 20)  # one masked 1 MiB text frame
            c.sendall(bytes([0x81, 0xFF]) + struct.pack(">Q", len(payload)) + b"\0\0\0\0" + payload[:65536])
            c.settimeout(5)
            closed = False
            try:
                while True:
                    d = c.recv(65536)
                    if not d:
                        closed = True
                        break
                    if d[:1] == b"\x88":  # a close frame
                        closed = True
                        break
            except ConnectionResetError:
                closed = True
            except socket.timeout:
                pass
            c.close()
            self.assertTrue(closed, "a 1 MiB message did not close its client")
        finally:
            for c in held:
                c.close()
            _, derr = interrupt(p)
            interrupt(node)
        self.assertIn("cannot accept a connection", derr)


if __name__ == "__main__":
    KINESPEC = sys.argv.pop(1)
    SHOT = sys.argv.pop(1)
    unittest.main(verbosity=2)
