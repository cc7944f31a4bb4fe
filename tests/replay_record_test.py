#!/usr/bin/python3
"""replay and record as a user runs them: real processes over loopback UDP and ZeroMQ, real CMU
clips (KINESPEC_CMU_DIR), recordings read back by an independent Python reader.

usage: /usr/bin/python3 tests/replay_record_test.py KINESPEC PYTHON_PROTO_DIR [--timing]
"""
import os
import signal
import socket
import subprocess
import sys
import tempfile
import time
import unittest

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from loopback import CMU, free_port, wait_until  # noqa: E402

KINESPEC = None
TIMING = False


class Recorder:
    """kinespec record in the background; waits until it is listening."""

    def __init__(self, args, out):
        self.proc = subprocess.Popen([KINESPEC, "record", *args, "-o", out], stderr=subprocess.PIPE, text=True)
        line = self.proc.stderr.readline()
        assert "recording on" in line, line

    def stop(self, sig=signal.SIGINT):
        """(What it has received is recorded before it stops: no need to wait for the sender.)"""
        self.proc.send_signal(sig)
        _, err = self.proc.communicate(timeout=10)
        assert self.proc.returncode == 0, err
        return err


def replay(*args, timeout=120):
    r = subprocess.run([KINESPEC, "replay", *args], capture_output=True, text=True, timeout=timeout)
    assert r.returncode == 0, r.stderr
    return r


def frames_of(entries):
    return [e.envelope.frame for e in entries if e.envelope.HasField("frame")]


def key(f):
    return (f.stream_id, f.session, f.sequence, f.capture_time_ns, tuple(f.positions), tuple(f.root_orientation))


class ReplayRecord(unittest.TestCase):
    def setUp(self):
        self.tmp = tempfile.TemporaryDirectory()
        self.d = self.tmp.name

    def tearDown(self):
        self.tmp.cleanup()

    def test_round_trip_identical(self):
        """CMU clips -> UDP -> record -> replay the recording over ZeroMQ -> record: the same
        frames, sequence numbers and descriptions."""
        import kspec_file
        clips = [os.path.join(CMU, "walk", "35_02.bvh"), os.path.join(CMU, "run", "09_03.bvh"),
                 os.path.join(CMU, "walk", "35_01.amc")]
        a = os.path.join(self.d, "a.kspec")
        port = free_port()
        rec = Recorder(["--udp", f"127.0.0.1:{port}"], a)
        replay(*clips, "--udp", f"127.0.0.1:{port}", "--speed", "4", "--id", "walker", "--quiet")
        rec.stop()
        ea, tail = kspec_file.read(a)
        self.assertIsNone(tail)
        fa = frames_of(ea)
        by_stream = {}
        for f in fa:
            by_stream.setdefault(f.stream_id, []).append(f.sequence)
        self.assertEqual(sorted(by_stream), ["09_03", "35_01", "walker"])
        self.assertEqual(by_stream["walker"], list(range(102)))
        self.assertEqual(by_stream["09_03"], list(range(32)))
        self.assertEqual(by_stream["35_01"], list(range(358)))
        descs = [e.envelope.description for e in ea if e.envelope.HasField("description")]
        self.assertGreaterEqual(len(descs), 3)
        walker = [d for d in descs if d.stream_id == "walker"][0]
        self.assertEqual(walker.skeleton_profile, "smpl")
        self.assertEqual(len(walker.joint_names) * 3, len(fa[0].positions) if fa[0].stream_id == "walker" else len(walker.joint_names) * 3)

        b = os.path.join(self.d, "b.kspec")
        port2 = free_port(socket.SOCK_STREAM)
        rec = Recorder(["--zmq", f"tcp://127.0.0.1:{port2}"], b)
        replay(a, "--zmq", f"tcp://127.0.0.1:{port2}", "--quiet")  # at the recorded pace
        rec.stop(signal.SIGTERM)
        eb, tail = kspec_file.read(b)
        self.assertIsNone(tail)
        self.assertEqual([key(f) for f in frames_of(eb)], [key(f) for f in fa])
        self.assertEqual([e.envelope.SerializeToString() for e in eb], [e.envelope.SerializeToString() for e in ea])
        # relative timing kept: replayed at speed 1, the recording spans what it spanned
        span_a = ea[-1].receive_time_ns - ea[0].receive_time_ns
        span_b = eb[-1].receive_time_ns - eb[0].receive_time_ns
        self.assertLess(abs(span_a - span_b), 0.05 * span_a)

    @staticmethod
    def _record_a_long_clip(out):
        """A recorder on a UDP port and a replay of a 10 s clip at 120 Hz into it, both running."""
        port = free_port()
        rec = Recorder(["--udp", f"127.0.0.1:{port}"], out)
        rp = subprocess.Popen([KINESPEC, "replay", os.path.join(CMU, "modern", "05_04.bvh"), "--udp",
                               f"127.0.0.1:{port}", "--quiet"])
        return rec, rp

    def test_interrupted_recording_is_complete(self):
        """SIGINT in the middle of a stream: every frame received is in the file, in order."""
        import kspec_file
        out = os.path.join(self.d, "int.kspec")
        rec, rp = self._record_a_long_clip(out)
        # in the middle of the stream: 150 frames (of 1200) on disk
        self.assertTrue(wait_until(lambda: os.path.exists(out) and os.path.getsize(out) > 150 * 400, 20))
        err = rec.stop(signal.SIGINT)
        rp.send_signal(signal.SIGINT)
        rp.wait(timeout=10)
        entries, tail = kspec_file.read(out)
        self.assertIsNone(tail)
        seqs = [f.sequence for f in frames_of(entries)]
        self.assertGreater(len(seqs), 100)
        self.assertEqual(seqs, list(range(len(seqs))))
        self.assertIn(f"{len(entries)} records", err)

    def test_a_recorder_held_up_keeps_when_each_frame_came(self):
        """The recorder stopped (SIGSTOP) for 0.6 s while a clip streams at 120 Hz: the frames
        that waited in its socket are recorded with the time each arrived (the kernel's stamp),
        not the time they were read, so a replay of the recording keeps the sender's pace. Read
        stamps put ~70 frames within microseconds of each other, 0.6 s after they were sent."""
        import kspec_file
        out = os.path.join(self.d, "held.kspec")
        rec, rp = self._record_a_long_clip(out)

        def wait_for_records(more_than):
            until = time.monotonic() + 20
            while time.monotonic() < until and (not os.path.exists(out) or os.path.getsize(out) <= more_than):
                time.sleep(0.02)
            return os.path.getsize(out) if os.path.exists(out) else 0

        size = wait_for_records(8)  # the stream flows (more than the file's header)
        rec.proc.send_signal(signal.SIGSTOP)
        stopped_ns = time.time_ns()
        time.sleep(0.6)  # the hold-up the recorder must see through (a stall is what is tested)
        resumed_ns = time.time_ns()
        rec.proc.send_signal(signal.SIGCONT)
        wait_for_records(size)
        rp.send_signal(signal.SIGINT)
        rp.wait(timeout=10)
        rec.stop()
        entries, tail = kspec_file.read(out)
        self.assertIsNone(tail)
        fr = [(e.receive_time_ns, e.envelope.frame.capture_time_ns) for e in entries if e.envelope.HasField("frame")]
        held = [c for _, c in fr if stopped_ns < c < resumed_ns]
        self.assertGreater(len(held), 30)  # sent while the recorder was stopped (~70 at 120 Hz)
        # replay stamps each frame as it sends it: arrival - send is the loopback's transit
        lag_ms = sorted((r - c) / 1e6 for r, c in fr)
        self.assertLess(lag_ms[-1], 100, lag_ms[-10:])
        self.assertGreaterEqual(lag_ms[0], 0)

    def test_torn_tail_is_reported_and_skipped(self):
        import kspec_file
        src = self._record_clip(os.path.join(CMU, "run", "09_01.bvh"))
        with open(src, "rb") as fh:
            data = fh.read()
        torn = os.path.join(self.d, "torn.kspec")
        with open(torn, "wb") as fh:
            fh.write(data[:-7])  # cut the last record short
        whole, tail = kspec_file.read(torn)
        self.assertIsNotNone(tail)
        r, again = self._replay_and_record(torn)
        self.assertIn("torn record", r.stderr)
        self.assertIn(f"{len(whole)} whole records", r.stderr)
        self.assertEqual(len(again), len(whole))

    def _record_clip(self, clip):
        src = os.path.join(self.d, "src.kspec")
        port = free_port()
        rec = Recorder(["--udp", f"127.0.0.1:{port}"], src)
        replay(clip, "--udp", f"127.0.0.1:{port}", "--speed", "10", "--quiet")
        rec.stop()
        return src

    def _replay_and_record(self, path):
        out = os.path.join(self.d, "again.kspec")
        port = free_port()
        rec = Recorder(["--udp", f"127.0.0.1:{port}"], out)
        r = replay(path, "--udp", f"127.0.0.1:{port}", "--speed", "10")
        rec.stop()
        import kspec_file
        again, tail = kspec_file.read(out)
        self.assertIsNone(tail)
        return r, again

    def test_damage_in_the_middle_loses_only_the_damaged_records(self):
        """A bit flip in record 40 and 300 junk bytes before record 120: replay names both byte
        ranges and sends every other record (before this, everything after the first damaged
        record was lost, reported as a tail problem)."""
        import kspec_file
        src = self._record_clip(os.path.join(CMU, "walk", "35_01.amc"))
        with open(src, "rb") as fh:
            data = bytearray(fh.read())
        recs, tail = kspec_file.records(bytes(data))
        self.assertIsNone(tail)
        n = len(recs)
        self.assertGreater(n, 130)
        s40, e40, _ = recs[40]
        s120 = recs[120][0]
        data[s40 + 30] ^= 0x01
        data[s120:s120] = os.urandom(300)
        damaged = os.path.join(self.d, "damaged.kspec")
        with open(damaged, "wb") as fh:
            fh.write(data)
        r, again = self._replay_and_record(damaged)
        self.assertIn(f"bytes {s40}..{e40} damaged", r.stderr)
        self.assertIn("checksum mismatch", r.stderr)
        self.assertIn(f"bytes {s120}..{s120 + 300} damaged", r.stderr)
        self.assertIn(f"2 damaged range(s), {e40 - s40 + 300} bytes skipped; {n - 1} whole records", r.stderr)
        src_entries = kspec_file.read(src)[0]
        want = [e.envelope.SerializeToString() for k, e in enumerate(src_entries) if k != 40]
        self.assertEqual([e.envelope.SerializeToString() for e in again], want)

    def test_version_1_recording_still_replays(self):
        import kspec_file
        src = self._record_clip(os.path.join(CMU, "walk", "35_02.bvh"))
        entries, _ = kspec_file.read(src)
        old = os.path.join(self.d, "old.kspec")
        kspec_file.write_v1(old, entries)
        r, again = self._replay_and_record(old)
        self.assertNotIn("warning", r.stderr)
        self.assertEqual([e.envelope.SerializeToString() for e in again],
                         [e.envelope.SerializeToString() for e in entries])

    def test_bad_input_is_a_clear_error(self):
        bad = os.path.join(self.d, "bad.kspec")
        with open(bad, "wb") as fh:
            fh.write(b"not a recording")
        r = subprocess.run([KINESPEC, "replay", bad, "--udp", "127.0.0.1:9"], capture_output=True, text=True, timeout=30)
        self.assertEqual(r.returncode, 1)
        self.assertIn("not a kinespec recording", r.stderr)
        r = subprocess.run([KINESPEC, "replay", os.path.join(CMU, "run", "09_01.bvh")], capture_output=True, text=True, timeout=30)
        self.assertEqual(r.returncode, 2)
        self.assertIn("exactly one of --udp", r.stderr)
        r = subprocess.run([KINESPEC, "replay", os.path.join(CMU, "run", "09_01.bvh"), "--udp", "127.0.0.1:99999"],
                           capture_output=True, text=True, timeout=30)
        self.assertNotEqual(r.returncode, 0)
        self.assertIn("99999", r.stderr)


    def test_labelled_ranges_of_a_recording_teach_as_the_clips_do(self):
        """A rehearsal recorded with two performers (35_02 as anna, 05_11 as ben) and a ranges file
        saying what each did: `kinespec train` learns from the ranges exactly what it learns from
        the two clips themselves (the same frames through the same pipeline: the same windows, so
        the same centroids, spreads and counts), and keeps where each example came from. A ranges
        file with a wrong line, and a range of a stream the recording does not have, are refused
        naming the file and line."""
        import json
        rec = os.path.join(self.d, "rehearsal.kspec")
        r = Recorder(["--udp", f"127.0.0.1:{(port := free_port())}"], rec)
        walk, modern = os.path.join(CMU, "walk", "35_02.bvh"), os.path.join(CMU, "modern", "05_11.bvh")
        replay(walk, modern, "--id", "anna", "--id", "ben", "--udp", f"127.0.0.1:{port}", "--speed", "2", "--quiet")
        r.stop()
        with open(os.path.join(self.d, "rehearsal.ranges.tsv"), "w") as f:
            f.write("stream\tstart\tend\tlabel\n# the whole of each performer\nanna\t0\t60\twalk\nben\t0\t60\tmodern\n")
        other = tempfile.TemporaryDirectory()
        self.addCleanup(other.cleanup)
        clips = other.name  # (not inside the recording's folder: there it would be a category)
        for c, path in (("walk", walk), ("modern", modern)):
            os.makedirs(os.path.join(clips, c))
            os.symlink(path, os.path.join(clips, c, os.path.basename(path)))
        with open(os.path.join(clips, "MANIFEST.tsv"), "w") as f:  # the rates replay sent them at
            f.write("category\tclip\tformat\tframes\tframe_rate_hz\nwalk\t35_02\tbvh\t\t30\nmodern\t05_11\tbvh\t\t30\n")
        models = {}
        for name, folder in (("ranges", self.d), ("clips", clips)):
            out = os.path.join(other.name, name + ".json")
            t = subprocess.run([KINESPEC, "train", folder, "-o", out], capture_output=True, text=True, timeout=120)
            self.assertEqual(t.returncode, 0, t.stderr)
            with open(out) as f:
                models[name] = json.load(f)
        a, b = models["ranges"]["classifier"], models["clips"]["classifier"]
        self.assertEqual(sorted(a["categories"]), ["modern", "walk"])
        order = [b["categories"].index(c) for c in a["categories"]]
        self.assertEqual(a["counts"], [b["counts"][i] for i in order])
        for ra, i in zip(a["centroids"], order):
            for x, y in zip(ra, b["centroids"][i]):
                self.assertAlmostEqual(abs(x), abs(y), places=9)  # (an LDA axis may come out turned)
        self.assertEqual(sorted(models["ranges"]["clips"]),
                         ["modern/rehearsal.kspec#ben@0.0-60.0", "walk/rehearsal.kspec#anna@0.0-60.0"])
        # what is wrong is said with the file and line
        with open(os.path.join(self.d, "rehearsal.ranges.tsv"), "w") as f:
            f.write("anna\t0\t60\twalk\nben\t0\tsixty\tmodern\n")
        t = subprocess.run([KINESPEC, "train", self.d, "-o", os.path.join(self.d, "x.json")], capture_output=True,
                           text=True, timeout=60)
        self.assertEqual(t.returncode, 1)
        self.assertIn("rehearsal.ranges.tsv:2: end 'sixty' is no number", t.stderr)
        with open(os.path.join(self.d, "rehearsal.ranges.tsv"), "w") as f:
            f.write("anna\t0\t60\twalk\ncarl\t1\t2\tmodern\n")
        t = subprocess.run([KINESPEC, "train", self.d, "-o", os.path.join(self.d, "x.json")], capture_output=True,
                           text=True, timeout=60)
        self.assertEqual(t.returncode, 1)
        self.assertIn("rehearsal.kspec: the range of line 2 (stream carl, 1.0 to 2.0 s): the recording has no "
                      "description of it", t.stderr)


class Timing(unittest.TestCase):
    def test_absolute_schedule_60s(self):
        """A 61 s clip at 60 Hz on an absolute schedule: the send time of frame n (its capture
        stamp) after 60 s is within 2 ms of start + n / rate (the median frame of the last
        second), and the error does not grow with time."""
        import kspec_file
        with tempfile.TemporaryDirectory() as d:
            clip = os.path.join(d, "long.bvh")
            subprocess.run([KINESPEC, "generate", "--style", "walk", "--duration", "61", "-o", clip], check=True)
            out = os.path.join(d, "t.kspec")
            port = free_port()
            rec = Recorder(["--udp", f"127.0.0.1:{port}"], out)
            replay(clip, "--udp", f"127.0.0.1:{port}", "--quiet", timeout=120)
            rec.stop()
            frames = frames_of(kspec_file.read(out)[0])
            self.assertEqual(len(frames), 61 * 60)
            # The schedule's start, estimated as the median of capture - n / rate over all
            # frames: the first frame's own stamp would carry its wake-up delay into every error
            # (beside CPU-heavy tests it once came 3.5 ms late, and every later frame looked 3.5 ms
            # early).
            offsets = sorted(f.capture_time_ns - f.sequence * 1e9 / 60 for f in frames)
            t0 = offsets[len(offsets) // 2]
            errs = [abs(f.capture_time_ns - (t0 + f.sequence * 1e9 / 60)) / 1e6 for f in frames]
            late = sorted(e for f, e in zip(frames, errs) if f.sequence >= 60 * 60)
            print(f"|send - schedule|: max {max(errs):.3f} ms overall, median {late[len(late) // 2]:.3f} ms "
                  f"and max {late[-1]:.3f} ms after 60 s", file=sys.stderr)
            # No drift: in the last second the schedule still holds (the median frame: a single
            # wake-up delayed by the OS is not drift), and the error does not grow with time
            # (least-squares slope over the 61 s, extrapolated to 60 s).
            self.assertLess(late[len(late) // 2], 2.0)
            t = [f.sequence / 60 for f in frames]
            signed = [(f.capture_time_ns - (t0 + f.sequence * 1e9 / 60)) / 1e6 for f in frames]
            n = len(t)
            mt, ms = sum(t) / n, sum(signed) / n
            slope = sum((a - mt) * (b - ms) for a, b in zip(t, signed)) / sum((a - mt) ** 2 for a in t)
            self.assertLess(abs(slope) * 60, 1.0)
            # Typical frames are on time. (No percentile near the top: ctest runs this beside
            # CPU-heavy tests, and a busy machine delays single wake-ups; that is not drift.)
            self.assertLess(sorted(errs)[len(errs) // 2], 1.0)


if __name__ == "__main__":
    KINESPEC = sys.argv.pop(1)
    sys.path.insert(0, sys.argv.pop(1))
    sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
    if "--timing" in sys.argv:
        sys.argv.remove("--timing")
        sys.argv.append("Timing")
    else:
        sys.argv.append("ReplayRecord")
    if not os.path.isdir(CMU):
        sys.exit(f"CMU clips not found at {CMU}; set KINESPEC_CMU_DIR")
    unittest.main(verbosity=2)
