#!/usr/bin/python3
"""The keypoint path on the skeleton generalization benchmark's clips
(issue 16): every clip of bench/pose_generalization.py (36 motions of 8
kinds and four skeleton families, the bodies and clothes it cycles), and
its three-dancer take, on the ring8 rig's geometry with 3 and with 8
cameras, through bench/keypoint_eval with the studio detector's default
faults. Nothing is fitted here: the keypoint path's options were set on
the development scenes of docs/keypoints.md (tests/data/scenes
label_cross_two, label_perfume, pose_dance); these clips were run after.

    /usr/bin/python3 bench/keypoint_generalization.py --build build [--frames 60]
        [--cameras 3,8] [--json out.json]

Prints a Markdown table per camera count (mean MPJPE per motion kind, the
worst clip, assembly and identity figures) and writes the JSON report. A
clip with no pose has a null MPJPE and counts as a miss.
"""
import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import pose_generalization as pg  # noqa: E402  (the clips, bodies and scene text)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--build", default="build")
    ap.add_argument("--frames", type=int, default=60)
    ap.add_argument("--cameras", default="3,8")
    ap.add_argument("--rig", default="ring8", choices=sorted(pg.RIGS))
    ap.add_argument("--json")
    args = ap.parse_args()
    tool = os.path.join(args.build, "bench", "keypoint_eval")
    if not os.path.exists(tool):
        sys.exit("no %s: build the project first" % tool)
    runs = []
    for i, c in enumerate(pg.CLIPS):
        if not os.path.exists(os.path.join(pg.ROOT, pg.CLIPS[c][0])):
            sys.exit("%s: missing clip file %s" % (c, pg.CLIPS[c][0]))
        person, frames = pg.clip_person(c, i, args.frames)
        runs.append((c, pg.CLIPS[c][1], pg.scene_text("%s-%s" % (c, args.rig), 100 + i, frames, args.rig, person)))
    for t, members in pg.TAKES.items():
        parts = [pg.clip_person(m, list(pg.CLIPS).index(m), args.frames) for m in members]
        runs.append((t, "take", pg.scene_text("%s-%s" % (t, args.rig), 300, min(f for _, f in parts), args.rig,
                                               "".join(p for p, _ in parts))))
    cells = []
    with tempfile.TemporaryDirectory(prefix="voxcap_kpgen_") as tmp:
        for name, kind, text in runs:
            scene = os.path.join(tmp, name + ".yaml")
            with open(scene, "w") as f:
                f.write(text)
            out = os.path.join(tmp, name + ".json")
            r = subprocess.run([tool, "--scene", scene, "--cameras", args.cameras, "--json", out],
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
            if r.returncode != 0:
                sys.exit("%s: keypoint_eval failed:\n%s" % (name, r.stderr[-2000:]))
            for cell in json.load(open(out)):
                cells.append({"clip": name, "kind": kind, "views": cell["views"],
                              "mpjpe_mm": cell["skeletons"]["refined"]["mpjpe_mm"],
                              "wrist_mm": cell["skeletons"]["refined"]["wrist_mm"],
                              "poses_fraction": cell["skeletons"]["poses_fraction"],
                              "assembled_right": cell["assembly"]["assembled_right"],
                              "id_switches": cell["identity"]["switches"],
                              "tracks": cell["identity"]["tracks"], "people": cell["people"],
                              "ms_median": cell["keypoints_frame_median_ms"]})
            print("  %-22s done" % name, file=sys.stderr, flush=True)
    for views in sorted({c["views"] for c in cells}):
        mine = [c for c in cells if c["views"] == views]
        print("\n%d views (%s geometry), %d clips, default detector faults\n" % (views, args.rig, len(mine)))
        print("| kind | clips | mean MPJPE mm | worst clip | wrists mm | assembled right | id switches | misses |")
        print("|---|---|---|---|---|---|---|---|")
        kinds = sorted({c["kind"] for c in mine}) + ["all"]
        for k in kinds:
            ks = [c for c in mine if k == "all" or c["kind"] == k]
            good = [c for c in ks if c["mpjpe_mm"] is not None]
            misses = len(ks) - len(good)
            mean = statistics.mean(c["mpjpe_mm"] for c in good) if good else None
            worst = max(good, key=lambda c: c["mpjpe_mm"]) if good else None
            wr = [c["wrist_mm"] for c in good if c["wrist_mm"] is not None]
            asm = [c["assembled_right"] for c in ks if c["assembled_right"] is not None]
            print("| %s | %d | %s | %s | %s | %s | %d | %d |" % (
                k, len(ks), "%.1f" % mean if mean is not None else "null",
                "%s %.1f" % (worst["clip"], worst["mpjpe_mm"]) if worst else "null",
                "%.1f" % statistics.mean(wr) if wr else "null",
                "%.3f" % min(asm) if asm else "null", sum(c["id_switches"] for c in ks), misses))
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"rig": args.rig, "frames": args.frames, "cells": cells}, f, indent=1)


if __name__ == "__main__":
    main()
