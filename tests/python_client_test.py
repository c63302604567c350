#!/usr/bin/python3
"""A second, independent client of voxcap: Python with Debian's python3-grpcio,
stubs generated from proto/voxcap.proto at build time. It runs a whole
session against the real voxcap-server binary (port 0, a real SQLite file)
and checks the HTTP mirror, the health service and server reflection.

Run by ctest (tests/CMakeLists.txt); by hand:
  /usr/bin/python3 tests/python_client_test.py --build build
"""
import argparse
import json
import os
import pathlib
import re
import signal
import subprocess
import sys
import tempfile
import time
import unittest
import urllib.error
import urllib.request

ARGS = None


def parse_args():
    p = argparse.ArgumentParser()
    p.add_argument("--build", required=True, help="the CMake build directory")
    p.add_argument("--source", default=str(pathlib.Path(__file__).resolve().parents[1]))
    args, rest = p.parse_known_args()
    return args, rest


class Server:
    """voxcap-server as a child process on ports chosen by the OS."""

    def __init__(self, build, db, extra=()):
        cmd = [os.path.join(build, "server", "voxcap-server"), "--grpc", "127.0.0.1:0", "--http",
               "127.0.0.1:0", "--db", db,
               "--codebook", os.path.join(build, "codebook", "default.vxcb"), *extra]
        self.proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, text=True)
        self.grpc = self.http = None
        deadline = time.time() + 60
        while time.time() < deadline:
            line = self.proc.stdout.readline()
            if not line:
                raise RuntimeError("voxcap-server exited: %s" % self.proc.wait())
            m = re.search(r"(gRPC|HTTP) on ([\d.]+):(\d+)", line)
            if m and m.group(1) == "gRPC":
                self.grpc = "%s:%s" % (m.group(2), m.group(3))
            elif m:
                self.http = "http://%s:%s" % (m.group(2), m.group(3))
            if "database" in line:
                return
        raise RuntimeError("voxcap-server did not start")

    def stop(self):
        self.proc.send_signal(signal.SIGTERM)
        return self.proc.wait(timeout=60)


class PythonClientTest(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        sys.path.insert(0, os.path.join(ARGS.build, "proto", "python"))
        global grpc, pb, rpc  # noqa: PLW0603 (the stubs exist only after the build)
        import grpc  # noqa: F401
        import voxcap_pb2 as pb  # noqa: F401
        import voxcap_pb2_grpc as rpc  # noqa: F401
        cls.tmp = tempfile.TemporaryDirectory(prefix="voxcap_python_")
        cls.dataset = os.path.join(cls.tmp.name, "dataset")
        subprocess.run([os.path.join(ARGS.build, "sim", "voxcap-studio"), "render", "--scene",
                        os.path.join(ARGS.source, "scenes", "two_people.yaml"), "--out",
                        cls.dataset, "--frames", "60", "--no-truth"], check=True,
                       stdout=subprocess.DEVNULL)
        cls.server = Server(ARGS.build, os.path.join(cls.tmp.name, "voxcap.db"))
        cls.channel = grpc.insecure_channel(cls.server.grpc)
        grpc.channel_ready_future(cls.channel).result(timeout=10)
        cls.stub = rpc.CaptureStub(cls.channel)

    @classmethod
    def tearDownClass(cls):
        cls.channel.close()
        code = cls.server.stop()
        cls.tmp.cleanup()
        assert code == 0, "graceful shutdown exits 0, got %s" % code

    def views(self, kind, index):
        names = sorted(os.listdir(os.path.join(self.dataset, kind)))
        out = []
        for n in names:
            with open(os.path.join(self.dataset, kind, n, "%06d.jpg" % index), "rb") as f:
                out.append(pb.View(jpeg=f.read()))
        return out

    def new_session(self, name):
        with open(os.path.join(self.dataset, "rig.yaml")) as f:
            rig = f.read()
        return self.stub.CreateSession(pb.CreateSessionRequest(name=name, rig=rig, rig_format="yaml"))

    def test_a_whole_session(self):
        s = self.new_session("python")
        self.assertEqual(s.state, pb.SESSION_OPEN)
        self.assertEqual(len(s.cameras), 8)
        self.assertEqual(len(s.joint_names), 17)
        self.assertEqual(s.joint_names[0], "pelvis")

        def background():
            for k in range(10):
                yield pb.FrameSet(session_id=s.id if k == 0 else 0, frame=k, views=self.views("background", k))
        summary = self.stub.UploadBackground(background())
        self.assertEqual(summary.frames, 10)

        with open(os.path.join(self.dataset, "dataset.yaml")) as f:
            fps = float(re.search(r"^fps: ([\d.]+)", f.read(), re.M).group(1))

        def frames():
            for f in range(60):
                yield pb.FrameSet(session_id=s.id if f == 0 else 0, frame=f,
                                  timestamp_us=int(round(f * 1e6 / fps)), views=self.views("frames", f))
        results = list(self.stub.StreamFrames(frames()))
        self.assertEqual([r.frame for r in results], list(range(60)), "one result per frame set, in order")
        for r in results:
            self.assertFalse(r.HasField("error"), r.error.message)
            self.assertGreater(r.timings.total_ms, 0)
        last = results[-1]
        self.assertEqual(len(last.people), 2, "both studio people are tracked")
        # Each view's segmentation quality: images were sent, so the ambiguous
        # share is set; once both people are tracked their predicted
        # silhouettes are filled.
        for r in results:
            self.assertEqual(len(r.views), len(self.views("frames", 0)))
            for q in r.views:
                self.assertTrue(q.HasField("ambiguous_fraction"))
                self.assertTrue(0 <= q.ambiguous_fraction <= 1 and 0 < q.foreground_fraction < 1)
        for q in last.views:
            self.assertTrue(q.HasField("predicted_empty_fraction"))
            self.assertLess(q.predicted_empty_fraction, 0.2)
        self.assertNotIn("segmentation_lost", [e.kind for r in results for e in r.events])
        # Against the studio's ground truth (gt/joints.jsonl): each skeleton
        # matched to the true person nearest its pelvis.
        with open(os.path.join(self.dataset, "gt", "joints.jsonl")) as f:
            truth = [json.loads(line) for line in f]
        errors = []
        for r in results[20:]:
            for p in r.people:
                self.assertEqual(len(p.joints), 51)
                got = [p.joints[3 * j:3 * j + 3] for j in range(17)]
                people = truth[r.frame]["people"]
                nearest = min(people, key=lambda t: sum((a - b) ** 2 for a, b in zip(t["joints"][0], got[0])))
                errors += [sum((a - b) ** 2 for a, b in zip(t, g)) ** 0.5 for t, g in zip(nearest["joints"], got)]
        mpjpe_mm = 1000 * sum(errors) / len(errors)
        print("\nPython client: MPJPE against the studio truth %.1f mm over %d joints" % (mpjpe_mm, len(errors)))
        self.assertLess(mpjpe_mm, 60)
        posed = sum(1 for r in results for p in r.people if len(p.joints))

        closed = self.stub.CloseSession(pb.CloseSessionRequest(session_id=s.id))
        self.assertEqual(closed.state, pb.SESSION_CLOSED)
        self.assertEqual(closed.frames_stored, 60)

        tracks = self.stub.ListTracks(pb.ListTracksRequest(session_id=s.id)).tracks
        self.assertEqual(len(tracks), 2)
        stored = 0
        for t in tracks:
            token = ""
            while True:
                page = self.stub.GetPoses(pb.GetPosesRequest(session_id=s.id, track=t.id, page_size=16,
                                                             page_token=token))
                stored += len(page.poses)
                self.assertLessEqual(len(page.poses), 16)
                token = page.next_page_token
                if not token:
                    break
        self.assertEqual(stored, posed, "every skeleton streamed is stored and paged back")
        csv = b"".join(c.data for c in self.stub.Export(pb.ExportRequest(session_id=s.id, format=pb.EXPORT_CSV)))
        self.assertEqual(csv.count(b"\n"), posed + 1)
        events = self.stub.ListEvents(pb.ListEventsRequest(session_id=s.id)).events
        self.assertEqual(sorted(e.track for e in events if e.kind == "enter"), sorted(t.id for t in tracks))

        # The HTTP mirror gives the same history.
        with urllib.request.urlopen("%s/v1/sessions/%d/tracks" % (self.server.http, s.id)) as r:
            body = json.load(r)
        self.assertEqual(sorted(int(t["id"]) for t in body["tracks"]), sorted(t.id for t in tracks))

    def test_errors_have_the_right_codes(self):
        with self.assertRaises(grpc.RpcError) as e:
            self.stub.GetSession(pb.GetSessionRequest(session_id=424242))
        self.assertEqual(e.exception.code(), grpc.StatusCode.NOT_FOUND)
        with self.assertRaises(grpc.RpcError) as e:
            self.stub.CreateSession(pb.CreateSessionRequest(rig="{not json", rig_format="json"))
        self.assertEqual(e.exception.code(), grpc.StatusCode.INVALID_ARGUMENT)
        self.assertIn("rig", e.exception.details())
        # HTTP: 400 with a JSON error body, 404 for an unknown session.
        req = urllib.request.Request(self.server.http + "/v1/sessions", data=b'{"rig": "x: ["}', method="POST")
        with self.assertRaises(urllib.error.HTTPError) as h:
            urllib.request.urlopen(req)
        self.assertEqual(h.exception.code, 400)
        self.assertEqual(json.load(h.exception)["error"]["status"], "INVALID_ARGUMENT")
        with self.assertRaises(urllib.error.HTTPError) as h:
            urllib.request.urlopen(self.server.http + "/v1/sessions/424242")
        self.assertEqual(h.exception.code, 404)

    def test_health_reflection_and_metrics(self):
        # grpc.health.v1.Health/Check with an empty request: status SERVING (1).
        check = self.channel.unary_unary("/grpc.health.v1.Health/Check")
        self.assertEqual(check(b""), b"\x08\x01")
        # Server reflection: list_services (field 7) names our service.
        info = self.channel.stream_stream("/grpc.reflection.v1alpha.ServerReflection/ServerReflectionInfo")
        reply = b"".join(info(iter([b"\x3a\x00"])))
        self.assertIn(b"voxcap.v1.Capture", reply)
        self.assertIn(b"grpc.health.v1.Health", reply)
        with urllib.request.urlopen(self.server.http + "/healthz") as r:
            self.assertEqual(r.read(), b"ok\n")
        with urllib.request.urlopen(self.server.http + "/metrics") as r:
            text = r.read().decode()
        self.assertRegex(text, r"(?m)^voxcap_frames_processed_total \d+$")
        self.assertRegex(text, r"(?m)^voxcap_segmentation_lost_total \d+$")
        self.assertIn('voxcap_stage_latency_seconds_bucket{stage="decode",le="+Inf"}', text)
        with urllib.request.urlopen(self.server.http + "/openapi.json") as r:
            api = json.load(r)
        self.assertTrue(api["openapi"].startswith("3."))
        self.assertIn("/v1/sessions/{session_id}/frames", api["paths"])


if __name__ == "__main__":
    ARGS, rest = parse_args()
    unittest.main(argv=[sys.argv[0], *rest], verbosity=2)
