#!/usr/bin/python3
"""Writes the fuzzers' seed corpora into tests/fuzz/corpus/<target>/.

Run from the project root after a build (the FrameSet seeds use the
generated Python stubs in build/proto/python):

    /usr/bin/python3 tests/fuzz/make_seeds.py --build build

The seeds are committed; this script only says where each came from.
"""
import argparse
import glob
import os
import struct
import subprocess
import sys
import zlib

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
CORPUS = os.path.join(ROOT, "tests", "fuzz", "corpus")

SMALL_RIG = """cameras:
  - name: c0
    image_width: 64
    image_height: 48
    camera_matrix: [60, 0, 32, 0, 60, 24, 0, 0, 1]
    distortion_coefficients: [0.01, -0.02, 0, 0, 0]
    rotation_matrix: [1, 0, 0, 0, 0, -1, 0, 1, 0]
    translation_vector: [0, 1, 4]
  - name: c1
    image_width: 64
    image_height: 48
    camera_matrix: [60, 0, 32, 0, 60, 24, 0, 0, 1]
    rotation_vector: [0.1, 0.2, 0.3]
    translation_vector: [0.5, 1, 4]
volume:
  min_corner: [-1, -1, 0]
  voxel_size: 0.1
  dims: [20, 20, 20]
"""


def put(target, name, data):
    d = os.path.join(CORPUS, target)
    os.makedirs(d, exist_ok=True)
    with open(os.path.join(d, name), "wb") as f:
        f.write(data if isinstance(data, bytes) else data.encode())


def rig_seeds():
    put("rig_fuzz", "small.yaml", b"\x00" + SMALL_RIG.encode())
    json_rig = ('{"cameras": [{"name": "c0", "image_width": 64, "image_height": 48, '
                '"camera_matrix": [60, 0, 32, 0, 60, 24, 0, 0, 1], "rotation_matrix": [1, 0, 0, 0, 0, -1, 0, 1, 0], '
                '"translation_vector": [0, 1, 4]}], "volume": {"min_corner": [-1, -1, 0], "voxel_size": 0.1, '
                '"dims": [20, 20, 20]}}')
    put("rig_fuzz", "small.json", b"\x01" + json_rig.encode())
    for i, path in enumerate(sorted(glob.glob(os.path.join(ROOT, "tests/data/uu-infomcv-4cam-1person/**/*.xml"),
                                              recursive=True))[:4]):
        put("rig_fuzz", "opencv%d.xml" % i, b"\x02" + open(path, "rb").read())
    put("rig_fuzz", "uu.yaml", b"\x00" + open(os.path.join(ROOT, "tests/data/uu-infomcv-4cam-1person/rig.yaml"),
                                                "rb").read())


def scene_seeds():
    for path in sorted(glob.glob(os.path.join(ROOT, "scenes", "*.yaml"))):
        put("scene_fuzz", os.path.basename(path), open(path, "rb").read())


def bvh_seeds():
    # The hierarchy of a shipped CMU clip with its first three frames.
    path = sorted(glob.glob(os.path.join(ROOT, "data/mocap/cmu/*.bvh")))[0]
    lines = open(path, "rb").read().decode("latin-1").splitlines()
    out = []
    frames_at = None
    for i, line in enumerate(lines):
        if line.strip().startswith("Frames:"):
            out.append("Frames: 3")
            frames_at = i
            continue
        out.append(line)
        if frames_at is not None and i >= frames_at + 4:
            break
    put("bvh_fuzz", "cmu_head.bvh", "\n".join(out) + "\n")


JPEG_WRITER = r"""
#include <turbojpeg.h>
#include <cstdio>
int main(int, char** argv) {
  unsigned char px[48][64][3];
  for (int y = 0; y < 48; ++y)
    for (int x = 0; x < 64; ++x) { px[y][x][0] = x * 4; px[y][x][1] = y * 5; px[y][x][2] = 128; }
  tjhandle h = tjInitCompress();
  unsigned char* out = nullptr; unsigned long n = 0;
  if (tjCompress2(h, &px[0][0][0], 64, 0, 48, TJPF_BGR, &out, &n, TJSAMP_420, 90, 0) != 0) return 1;
  FILE* f = std::fopen(argv[1], "wb"); std::fwrite(out, 1, n, f); std::fclose(f);
  return 0;
}
"""


def small_jpeg(build):
    """A 64x48 JPEG (the small rig's size), written with TurboJPEG."""
    path = os.path.join(build, "fuzz_seed.jpg")
    if not os.path.exists(path):
        src = os.path.join(build, "fuzz_seed_jpeg.cc")
        open(src, "w").write(JPEG_WRITER)
        exe = os.path.join(build, "fuzz_seed_jpeg")
        subprocess.run(["g++", src, "-o", exe, "-lturbojpeg"], check=True)
        subprocess.run([exe, path], check=True)
    return open(path, "rb").read()


def image_seeds(build):
    # A hand-made 1x1 PNG, raw buffers, and a small JPEG.
    png = b"\x89PNG\r\n\x1a\n"
    def chunk(kind, data):
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data) & 0xffffffff)
    raw = b"".join(b"\x00" + bytes([x * 16 % 256, 100, 200] * 1) * 1 for x in range(1))
    png += chunk(b"IHDR", struct.pack(">IIBBBBB", 1, 1, 8, 2, 0, 0, 0))
    png += chunk(b"IDAT", zlib.compress(raw)) + chunk(b"IEND", b"")
    put("image_fuzz", "one.png", b"\x01\x00\x00" + png)
    put("image_fuzz", "raw_bgr_4x2", b"\x02\x04\x02" + bytes(range(24)))
    put("image_fuzz", "raw_gray_4x2", b"\x04\x04\x02" + bytes(range(8)))
    put("image_fuzz", "small.jpg", b"\x00\x00\x00" + small_jpeg(build))


def http_seeds():
    reqs = {
        "healthz": "GET /healthz HTTP/1.1\r\nHost: x\r\n\r\n",
        "sessions": "GET /v1/sessions HTTP/1.1\r\nHost: x\r\nAuthorization: Bearer fuzz-token\r\n\r\n",
        "session": "GET /v1/sessions/1 HTTP/1.1\r\nHost: x\r\nCookie: a=b; voxcap_token=fuzz-token\r\n\r\n",
        "poses": "GET /v1/sessions/1/tracks/1/poses?from_us=0&to_us=100&page_size=2&page_token=3&token=fuzz-token "
                 "HTTP/1.1\r\nHost: x\r\n\r\n",
        "export": "GET /v1/sessions/1/export?format=csv&track=1 HTTP/1.1\r\nHost: x\r\n"
                  "Authorization: Bearer fuzz-token\r\n\r\n",
        "static": "GET /index.html?token=fuzz-token HTTP/1.1\r\nHost: x\r\n\r\n",
        "head": "HEAD /%2e%2e/index.html HTTP/1.1\r\nHost: x\r\n\r\n",
        "presence": "GET /v1/sessions/1/presence?track=1&max_gap_frames=3 HTTP/1.1\r\nHost: x\r\n"
                    "Authorization: Bearer fuzz-token\r\n\r\n",
        "events": "GET /v1/sessions/1/events?from_us=1 HTTP/1.1\r\nHost: x\r\nAuthorization: Bearer fuzz-token\r\n\r\n",
        "metrics": "GET /metrics HTTP/1.1\r\nHost: x\r\nAuthorization: Bearer fuzz-token\r\n\r\n",
    }
    body = '{"name": "f", "rig": %s}' % __import__("json").dumps(SMALL_RIG)
    reqs["create"] = ("POST /v1/sessions HTTP/1.1\r\nHost: x\r\nAuthorization: Bearer fuzz-token\r\n"
                      "Content-Type: application/json\r\nContent-Length: %d\r\n\r\n%s" % (len(body), body))
    fs = '{"session_id": "1", "frame": "5", "timestamp_us": "1000", "views": [{"mask": {"width": 64, "height": 48, ' \
         '"bits": "AAAA"}}]}'
    reqs["frames"] = ("POST /v1/sessions/1/frames HTTP/1.1\r\nHost: x\r\nAuthorization: Bearer fuzz-token\r\n"
                      "Content-Length: %d\r\n\r\n%s" % (len(fs), fs))
    reqs["close"] = "POST /v1/sessions/9/close HTTP/1.1\r\nHost: x\r\nAuthorization: Bearer fuzz-token\r\n\r\n"
    for name, r in reqs.items():
        put("http_fuzz", name, r)


def frameset_seeds(build):
    sys.path.insert(0, os.path.join(build, "proto", "python"))
    import voxcap_pb2 as pb
    jpeg = small_jpeg(build)
    f = pb.FrameSet(session_id=1, frame=1, timestamp_us=33333)
    for _ in range(2):
        f.views.add(jpeg=jpeg)
    put("frameset_fuzz", "jpeg_pair", f.SerializeToString())
    f = pb.FrameSet(session_id=1, frame=2, timestamp_us=66666)
    for _ in range(2):
        v = f.views.add()
        v.mask.width, v.mask.height = 64, 48
        v.mask.bits = bytes([0x0f] * (8 * 48))
    put("frameset_fuzz", "masks", f.SerializeToString())
    f = pb.FrameSet(session_id=1, frame=3, timestamp_us=99999)
    for _ in range(2):
        v = f.views.add()
        v.raw.width, v.raw.height, v.raw.format = 64, 48, pb.PIXEL_GRAY8
        v.raw.data = bytes(64 * 48)
    put("frameset_fuzz", "raw_gray", f.SerializeToString())
    # A keypoint frame set: one person's 17 keypoints (x y confidence) in each view.
    f = pb.FrameSet(session_id=1, frame=4, timestamp_us=133332)
    for _ in range(2):
        d = f.views.add().detections.add()
        for k in range(17):
            d.keypoints.extend([20.0 + k, 10.0 + 2 * k, 0.9])
    put("frameset_fuzz", "keypoints", f.SerializeToString())


def websocket_seeds():
    def frame(opcode, payload, fin=True, mask=b"\x01\x02\x03\x04"):
        head = bytes([(0x80 if fin else 0) | opcode])
        n = len(payload)
        if n < 126:
            head += bytes([0x80 | n])
        else:
            head += bytes([0x80 | 126]) + struct.pack(">H", n)
        return head + mask + bytes(b ^ mask[i % 4] for i, b in enumerate(payload))
    put("websocket_fuzz", "text", frame(1, b"hello"))
    put("websocket_fuzz", "ping_close", frame(9, b"p") + frame(8, struct.pack(">H", 1000) + b"bye"))
    put("websocket_fuzz", "fragments", frame(1, b"ab", fin=False) + frame(0, b"cd"))
    put("websocket_fuzz", "binary_long", frame(2, bytes(300)))


def codebook_seeds(build):
    """A real codebook from one shipped clip, sampled sparsely (a few dozen entries)."""
    cb = os.path.join(build, "fuzz_seed.vxcb")
    clip = sorted(glob.glob(os.path.join(ROOT, "data/mocap/cmu/*.bvh")))[0]
    subprocess.run([os.path.join(build, "sim", "voxcap-codebook"), "--threads", "1", "build", clip, "--fps", "1",
                    "-o", cb], check=True, stdout=subprocess.DEVNULL)
    data = open(cb, "rb").read()
    put("codebook_fuzz", "small", data[8:-8])  # the body: the fuzzer adds magic and checksum


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--build", default=os.path.join(ROOT, "build"))
    a = ap.parse_args()
    rig_seeds()
    scene_seeds()
    bvh_seeds()
    image_seeds(a.build)
    http_seeds()
    frameset_seeds(a.build)
    websocket_seeds()
    codebook_seeds(a.build)


if __name__ == "__main__":
    main()
