#!/usr/bin/python3
"""The clothing x room benchmark (issue 14): one person walking past the
8-camera ring in every garment of the list, in every room look, each cell a
studio scene evaluated by voxcap-eval (segmentation F1 against the true
masks, shadow pixels kept as background, hull recall and precision against
the true voxels, and whether the person was found: skeletons against the
true joints, a miss counted, never scored as 0 mm).

    /usr/bin/python3 bench/clothing_rooms.py --build build [--frames 30]
        [--json out.json] [--only white_black] [--rooms studio,wood_white]
        [--each-garment-once] [--texture-cue] [--carve-votes 1] [--abstain] [--guide off|all|tracked]
        [--held-out] [--check]

Prints a Markdown table (the one in docs/segmentation.md) and writes the
JSON report. Nothing here is fitted: garments and rooms are fixed lists,
the motion is a shipped CMU clip the segmentation was never tuned on.
"""
import argparse
import json
import os
import subprocess
import sys
import tempfile

# Shirt and trousers, RGB albedo in [0, 1]. "floor" and "wall" are filled
# in from the room (garments that match the room are the hard case).
GARMENTS = {
    "saturated": ([0.80, 0.15, 0.15], [0.10, 0.20, 0.60]),
    "skin_khaki": ([0.80, 0.60, 0.48], [0.62, 0.55, 0.38]),
    "mid_grey": ([0.45, 0.45, 0.45], [0.45, 0.45, 0.45]),
    "dark_grey": ([0.18, 0.18, 0.19], [0.16, 0.16, 0.17]),
    "black": ([0.05, 0.05, 0.05], [0.05, 0.05, 0.06]),
    "white_black": ([0.92, 0.92, 0.90], [0.05, 0.05, 0.06]),
    "floor_matching": ("floor", "floor"),
    "wall_matching": ("wall", "wall"),
}
# The floor's and walls' mean albedo of each look (sim/scene.cc presets; the
# studio's walls are four paints, this is their mean).
ROOMS = {
    "studio": {"floor": [0.50, 0.50, 0.53], "wall": [0.645, 0.68, 0.71]},
    "wood_white": {"floor": [0.62, 0.47, 0.31], "wall": [0.88, 0.87, 0.84]},
    "dark_carpet": {"floor": [0.11, 0.10, 0.10], "wall": [0.645, 0.68, 0.71]},
    "cluttered": {"floor": [0.50, 0.50, 0.53], "wall": [0.645, 0.68, 0.71]},
    # The real uu-infomcv room (background-plate mode, its 4 cameras): the
    # mean of footage frame 0 over cameras 1, 3 and 4 (floor: the lower
    # third's centre, a green carpet; walls: a band at 30 % of the height),
    # divided by the studio's floor lighting factor 0.95.
    "uu_plate": {"floor": [0.21, 0.63, 0.55], "wall": [0.59, 0.81, 0.81]},
}
PLATE = "tests/data/uu-infomcv-4cam-1person"

# --held-out: garments of the same kinds in other colours, another clip,
# another place and heading, and (studio rooms) a 6-camera ring at another
# radius, height and resolution. Nothing of the method was chosen on these.
HELD_OUT_GARMENTS = {
    "saturated": ([0.15, 0.55, 0.20], [0.55, 0.30, 0.10]),
    "skin_khaki": ([0.66, 0.46, 0.36], [0.70, 0.62, 0.45]),
    "mid_grey": ([0.50, 0.50, 0.52], [0.40, 0.40, 0.41]),
    "dark_grey": ([0.25, 0.24, 0.22], [0.20, 0.20, 0.22]),
    "black": ([0.03, 0.03, 0.04], [0.08, 0.07, 0.07]),
    "white_black": ([0.85, 0.86, 0.88], [0.08, 0.09, 0.14]),
    "floor_matching": ("floor", "floor"),
    "wall_matching": ("wall", "wall"),
}
HELD_OUT = {"clip": "mocap/cmu/131_03.bvh", "position": "[0.4, -0.2]", "heading": 140, "offset": 1.0,
            "plate_position": "[-0.2, -1.0]",
            "ring": "{cameras: 6, radius_m: 3.6, height_m: 2.3, width: 800, height: 600, hfov_deg: 62}"}
DEFAULT = {"clip": "mocap/cmu/18_01.bvh", "position": "[-0.5, 0.3]", "heading": 20, "offset": 2.0,
           "plate_position": "[-0.7, -0.6]",
           "ring": "{cameras: 8, radius_m: 4.0, height_m: 2.6, width: 640, height: 480, hfov_deg: 68}"}

SCENE = """name: {name}
seed: 7
fps: 30
frames: {frames}
background_frames: 10
rig:
  ring: {ring}
volume: {{min_corner: [-2, -2, 0], voxel_size_m: 0.03, dims: [134, 134, 70]}}
room: {{look: {room}}}
people:
  - bvh: {clip}
    position: {position}
    heading_deg: {heading}
    time_offset_s: {offset}
    clothing: {{shirt: {shirt}, pants: {pants}, long_sleeves: true}}
lighting: {{drift: 0.25, period_s: 4}}
shadows: {{strength: 0.5}}
"""


# The plate room: the real rig and its empty-room footage; the volume is the
# floor region all four cameras see (tests/real_data_test), at 30 mm.
PLATE_SCENE = """name: {name}
seed: 7
fps: 30
frames: {frames}
background_frames: 10
room: {{plate: {plate}}}
volume: {{min_corner: [-1.75, -2.05, 0], voxel_size_m: 0.03, dims: [109, 112, 67]}}
people:
  - bvh: {clip}
    position: {plate_position}
    heading_deg: {heading}
    time_offset_s: {offset}
    clothing: {{shirt: {shirt}, pants: {pants}, long_sleeves: true}}
lighting: {{drift: 0.25, period_s: 4}}
shadows: {{strength: 0.5}}
"""


def figure(v, fmt):
    return "null" if v is None else fmt % v


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--build", default="build")
    ap.add_argument("--frames", type=int, default=30)
    ap.add_argument("--json", default="clothing_rooms.json")
    ap.add_argument("--only", default="", help="comma-separated garments (default: all)")
    ap.add_argument("--rooms", default="", help="comma-separated room looks (default: all)")
    ap.add_argument("--each-garment-once", action="store_true",
                    help="each garment in one room only, the rooms in turn (CI's subset)")
    ap.add_argument("--texture-cue", action="store_true",
                    help="segment with the texture cue on (voxcap-eval --texture-cue)")
    ap.add_argument("--carve-votes", type=int, default=0,
                    help="carve k-of-n: voxels survive this many cameras saying background (voxcap-eval --carve-votes)")
    ap.add_argument("--abstain", action="store_true",
                    help="carve with cross-view abstention (voxcap-eval --abstain)")
    ap.add_argument("--guide", default="off", choices=["off", "all", "tracked"],
                    help="guided carving: off (the default), all (tracked people and the voxels of nobody yet), "
                         "tracked people only (voxcap-eval --guide)")
    ap.add_argument("--held-out", action="store_true",
                    help="the held-out variant: other garment colours of each kind, another clip and place, "
                         "a 6-camera ring in the studio rooms")
    ap.add_argument("--check", action="store_true",
                    help="fail unless every cell is reported as it must be: a person never found "
                         "has no error figure (null, never 0 mm), one found has one")
    args = ap.parse_args()
    evaluator = os.path.join(args.build, "bench", "voxcap-eval")
    if not os.access(evaluator, os.X_OK):
        sys.exit("no %s: build first (scripts/build.sh)" % evaluator)
    garments = [g for g in args.only.split(",") if g] or list(GARMENTS)
    rooms = [r for r in args.rooms.split(",") if r] or list(ROOMS)
    for g in garments:
        if g not in GARMENTS:
            sys.exit("unknown garment %s (expected one of %s)" % (g, ", ".join(GARMENTS)))
    for r in rooms:
        if r not in ROOMS:
            sys.exit("unknown room %s (expected one of %s)" % (r, ", ".join(ROOMS)))
    cells = []
    with tempfile.TemporaryDirectory(prefix="voxcap_clothing_") as tmp:
        if args.each_garment_once:
            plan = [(rooms[i % len(rooms)], g) for i, g in enumerate(garments)]
        else:
            plan = [(room, g) for room in rooms for g in garments]
        for room, g in plan:
            if True:
                table = HELD_OUT_GARMENTS if args.held_out else GARMENTS
                setup = HELD_OUT if args.held_out else DEFAULT
                shirt, pants = (ROOMS[room][c] if isinstance(c, str) else c for c in table[g])
                name = "%s-%s" % (room, g)
                scene = os.path.join(tmp, name + ".yaml")
                with open(scene, "w") as f:
                    if room == "uu_plate":
                        plate = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", PLATE)
                        f.write(PLATE_SCENE.format(name=name, frames=args.frames, plate=plate, shirt=shirt,
                                                   pants=pants, **setup))
                    else:
                        f.write(SCENE.format(name=name, frames=args.frames, room=room, shirt=shirt, pants=pants,
                                             **setup))
                report = os.path.join(tmp, name + ".json")
                print("%-28s ..." % name, end=" ", flush=True, file=sys.stderr)
                cmd = [evaluator, "--scene", scene, "--report", report, "--pixel-classes"]
                if args.texture_cue:
                    cmd.append("--texture-cue")
                if args.carve_votes:
                    cmd += ["--carve-votes", str(args.carve_votes)]
                if args.abstain:
                    cmd.append("--abstain")
                cmd += ["--guide", args.guide]
                run = subprocess.run(cmd,
                                     stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
                cell = {"room": room, "garment": g, "shirt": shirt, "pants": pants}
                if run.returncode != 0:
                    cell["error"] = run.stdout[-2000:]
                    print("FAILED", file=sys.stderr)
                    cells.append(cell)
                    continue
                with open(report) as f:
                    rep = json.load(f)
                seg, hull = rep["segmentation"], rep["hull"]
                score = (rep.get("pose") or {}).get("score") or {}
                cell.update({
                    "f1_min": seg["f1_min"],
                    "f1_median": seg["f1_median"],
                    "shadow_as_background_min": seg.get("shadow_as_background_fraction_min"),
                    # Where the person's true pixels went (before the mask's clean-up).
                    "person_pixels_as": seg.get("person_pixels_as"),
                    # The pipeline's path (sparse segmentation, guided carving when on);
                    # the full masks' hull beside it.
                    "hull_recall": hull["sparse_recall_fraction"],
                    "hull_precision": hull["sparse_precision_fraction"],
                    "hull_recall_full_masks": hull["recall_fraction"],
                    "guided_voxels_per_frame": hull.get("guided_voxels_per_frame"),
                    "abstained_voxels_per_frame": hull.get("abstained_voxels_per_frame"),
                    "missed_by_background_votes": hull.get("missed_by_background_votes"),
                    "ids": rep["labeling"].get("tracks"),
                    "person_frames": score.get("truth_poses"),
                    "missing_person_frames": score.get("missing_poses"),
                    "found_fraction": score.get("poses_fraction"),
                    "mpjpe_mm": (score.get("refined") or {}).get("mpjpe_mm"),
                })
                print("F1 min %.3f, hull recall %.3f, found %s" %
                      (cell["f1_min"], cell["hull_recall"], figure(cell["found_fraction"], "%.2f")),
                      file=sys.stderr)
                cells.append(cell)
    with open(args.json, "w") as f:
        json.dump({"frames": args.frames, "texture_cue": args.texture_cue, "carve_votes": args.carve_votes, "abstain": args.abstain, "guide": args.guide,
                   "held_out": args.held_out,
                   "cells": cells}, f, indent=1)
    print("| room | garment | F1 min / median | person pixels read as room / shadow / highlight "
          "| shadows kept as background | hull recall / precision | person-frames found | MPJPE |")
    print("|---|---|---|---|---|---|---|---|")
    for c in cells:
        if "error" in c:
            print("| %s | %s | failed: %s | | | | | |" % (c["room"], c["garment"], c["error"].splitlines()[-1:]))
            continue
        pa = c["person_pixels_as"] or {}
        split = " / ".join(figure(pa.get(k), "%.2f") for k in ("background", "shadow", "highlight"))
        print("| %s | %s | %.3f / %.3f | %s | %s | %.3f / %.3f | %s | %s |" % (
            c["room"], c["garment"], c["f1_min"], c["f1_median"], split,
            figure(c["shadow_as_background_min"], "%.3f"), c["hull_recall"], c["hull_precision"],
            "null" if c["found_fraction"] is None else "%.2f (%d missing)" % (c["found_fraction"],
                                                                              c["missing_person_frames"]),
            figure(c["mpjpe_mm"], "%.1f mm")))
    print("report: %s" % args.json, file=sys.stderr)
    bad = [c for c in cells if "error" in c]
    if args.check:
        for c in cells:
            if "error" in c:
                continue
            found, mpjpe = c["found_fraction"], c["mpjpe_mm"]
            if found is None or (found == 0) != (mpjpe is None) or mpjpe == 0:
                print("check: %s-%s reports found %r with MPJPE %r" % (c["room"], c["garment"], found, mpjpe),
                      file=sys.stderr)
                bad.append(c)
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
