#!/usr/bin/python3
"""The skeleton generalization benchmark (issue 15): k-fold over motion
clips, where the codebook of each fold never holds the clip evaluated nor
another take of the same motion by the same actor; every clip on several
rigs and body sizes; skeletons against the true joints through the whole
pipeline (render -> JPEG -> segmentation -> carving -> labeling -> pose)
with pose_eval. A person never found is a miss (null), never 0 mm.

    /usr/bin/python3 bench/pose_generalization.py --build build [--folds 5]
        [--rigs ring8,ring6_hd,ring4,ceiling8] [--clips 131_01,bandai1_punch]
        [--kinds walk,dance] [--frames 60] [--pool default|all]
        [--extra-mocap ../shared/data/mocap] [--json out.json] [--check]

--cache DIR keeps each fold's codebook (keyed by the builder binary, its
inputs and recipe) and each cell's pose-stage input (pose_eval --record;
keyed by the scene text) in DIR; a later run with the same DIR builds no
codebook it has and replays the recorded cells through the pose stage alone
(pose_eval --replay), about eight times faster. The recordings go stale when
segmentation, carving or labeling change: clear DIR then.

--check (the CI smoke test): every run reported, a clip with no pose has
a null MPJPE, and no fold's codebook holds a clip of a group it evaluates.

Prints a Markdown table per rig (the one in docs/pose.md) and writes the
JSON report. Nothing here is fitted: the clips, rigs and bodies are fixed
lists chosen before any figure was read; the folds are by actor and motion
group, assigned in sorted order.

Codebook pools: `default` is the shipped default codebook's clips (every CMU
take the project ships: data/mocap/cmu and data/mocap/cmu-more.tar.xz, which
the build unpacks into BUILD/mocap/cmu-more) minus each fold's groups; the
default --render hull --fps 30 is the shipped recipe. `small` is the 8 clips
of data/mocap/cmu alone (the default codebook before 2026-12-25). `all` adds
to `default` every BVH under --extra-mocap (the development set, the CMU
iClone re-exports and the Bandai dataset-1 clips in ../shared/data/mocap),
again minus each fold's groups; `cmu` adds only the CMU takes among them
(the ones whose terms allow a shipped default).
"""
import argparse
import hashlib
import json
import math
import os
import re
import statistics
import subprocess
import sys
import tempfile
import time

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..")

# id: (file under the project, motion kind, BVH family, travels across the room)
CLIPS = {
    "131_01": ("data/mocap/cmu/131_01.bvh", "walk", "cmu-mb", True),
    "002_01": ("data/mocap/cmu/002_01.bvh", "walk", "iclone", True),
    "bandai1_walk": ("tests/data/mocap/dataset-1_walk_normal_001.bvh", "walk", "bandai", True),
    "bandai1_walk_old": ("tests/data/mocap/eval/dataset-1_walk_old_001.bvh", "walk", "bandai", True),
    "bandai1_walk_tired": ("tests/data/mocap/eval/dataset-1_walk_tired_001.bvh", "walk", "bandai", True),
    "bandai1_walk_back": ("tests/data/mocap/eval/dataset-1_walk-back_normal_001.bvh", "walk", "bandai", True),
    "bandai2_walk": ("tests/data/mocap/eval/dataset-2_walk_normal_001.bvh", "walk", "bandai", True),
    "002_03": ("data/mocap/cmu/002_03.bvh", "run", "iclone", True),
    "bandai1_run": ("tests/data/mocap/eval/dataset-1_run_normal_001.bvh", "run", "bandai", True),
    "bandai2_run": ("tests/data/mocap/eval/dataset-2_run_normal_001.bvh", "run", "bandai", True),
    "bandai1_dash": ("tests/data/mocap/eval/dataset-1_dash_normal_001.bvh", "run", "bandai", True),
    "05_20": ("data/mocap/cmu/05_20-mb.bvh", "dance", "cmu-mb", False),
    "bandai1_dance": ("tests/data/mocap/eval/dataset-1_dance-short_normal_001.bvh", "dance", "bandai", False),
    "bandai1_punch": ("tests/data/mocap/eval/dataset-1_punch_normal_002.bvh", "punch", "bandai", False),
    "bandai1_slash": ("tests/data/mocap/eval/dataset-1_slash_normal_001.bvh", "punch", "bandai", False),
    "bandai1_bow": ("tests/data/mocap/eval/dataset-1_bow_normal_001.bvh", "bow", "bandai", False),
    "bandai1_byebye": ("tests/data/mocap/eval/dataset-1_byebye_normal_001.bvh", "wave", "bandai", False),
    "bandai2_wave_both": ("tests/data/mocap/eval/dataset-2_wave-both-hands_normal_001.bvh", "wave", "bandai", False),
    "bandai2_wave_right": ("tests/data/mocap/eval/dataset-2_wave-right-hand_normal_001.bvh", "wave", "bandai", False),
    "002_06": ("tests/data/mocap/eval/002_06.bvh", "reach", "iclone", False),
    "bandai2_raise_both": ("tests/data/mocap/eval/dataset-2_raise-up-both-hands_normal_001.bvh", "reach", "bandai",
                           False),
    "bandai1_guide": ("tests/data/mocap/eval/dataset-1_guide_normal_001.bvh", "reach", "bandai", False),
    "001_08_sit": ("tests/data/mocap/001_08.bvh", "sit", "iclone", False),
    "01_01": ("data/mocap/cmu/01_01.bvh", "jump", "cmu-mb", True),
    "131_03": ("data/mocap/cmu/131_03.bvh", "jump", "cmu-mb", False),
    "002_04": ("data/mocap/cmu/002_04.bvh", "jump", "iclone", False),
    "bandai2_turn_left": ("tests/data/mocap/eval/dataset-2_walk-turn-left_normal_001.bvh", "turn", "bandai", True),
    "bandai2_turn_right": ("tests/data/mocap/eval/dataset-2_walk-turn-right_normal_001.bvh", "turn", "bandai", True),
    "pirouette": ("tests/data/mocap/pirouette.bvh", "spin", "daz", False),
    "005_02": ("tests/data/mocap/eval/005_02.bvh", "spin", "iclone", False),
    "bandai1_kick": ("tests/data/mocap/eval/dataset-1_kick_normal_001.bvh", "spin", "bandai", False),
    "18_01": ("data/mocap/cmu/18_01.bvh", "handshake", "cmu-amc", False),
    "aachan": ("tests/data/mocap/aachan.bvh", "dance", "perfume", False),
    "kashiyuka": ("tests/data/mocap/kashiyuka.bvh", "dance", "perfume", False),
    "nocchi": ("tests/data/mocap/nocchi.bvh", "dance", "perfume", False),
}
# Clip windows that are not 30 % into the clip: (clip time at scene time 0,
# extra scene keys). The seated part of the playground take, lowered to
# chair height (as the labeling tests use it); the Perfume take where all
# three dance (the labeling tests' window).
WINDOWS = {
    "001_08_sit": (11.5, "elevation_m: -1.0, "),
    "aachan": (35.0, "keep_world: true, "),
    "kashiyuka": (35.0, "keep_world: true, "),
    "nocchi": (35.0, "keep_world: true, "),
}
# Several people in one take, scored against the same clips alone.
TAKES = {
    "perfume_trio": ["aachan", "kashiyuka", "nocchi"],
}

RIGS = {
    "ring8": dict(cameras=8, radius=4.2, height=2.6, target="[0, 0, 0.9]", width=640, height_px=480, hfov=68,
                  distortion="[-0.12, 0.03, 0, 0, 0]", voxel=0.03),
    "ring6_hd": dict(cameras=6, radius=4.0, height=2.4, target="[0, 0, 0.9]", width=1280, height_px=720, hfov=80,
                     distortion="[-0.28, 0.08, 0, 0, 0]", voxel=0.03),
    "ring4": dict(cameras=4, radius=4.2, height=2.6, target="[0, 0, 0.9]", width=640, height_px=480, hfov=68,
                  distortion="[-0.12, 0.03, 0, 0, 0]", voxel=0.03),
    "ceiling8": dict(cameras=8, radius=2.6, height=3.1, target="[0, 0, 0.6]", width=640, height_px=480, hfov=90,
                     distortion="[-0.2, 0.05, 0, 0, 0]", voxel=0.035),
}

# Bodies, cycled over the clips in list order: standing height (m), build.
BODIES = [(1.50, "slim"), (1.95, "heavy"), (1.62, "average"), (1.85, "slim"), (1.70, "heavy"), (1.78, "average")]
CLOTHES = [("[0.75, 0.18, 0.15]", "[0.15, 0.18, 0.35]"), ("[0.2, 0.55, 0.3]", "[0.2, 0.2, 0.45]"),
           ("[0.25, 0.3, 0.7]", "[0.5, 0.45, 0.35]")]

SCENE = """name: {name}
seed: {seed}
fps: 30
frames: {frames}
background_frames: 12
rig:
  ring: {{cameras: {cameras}, radius_m: {radius}, height_m: {height}, target: {target}, width: {width},
         height: {height_px}, hfov_deg: {hfov}, distortion: {distortion}, yaw_jitter_deg: 2}}
volume: {{min_corner: [-2.1, -2.1, 0], voxel_size_m: {voxel}, max_corner: [2.1, 2.1, 2.2]}}
people:
{people}lighting: {{drift: 0.25, period_s: 3.0}}
shadows: {{strength: 0.45, softness_m: 0.25}}
noise_sigma: 3
jpeg_quality: 85
"""


def group_of(path):
    """The actor/motion group of a BVH file: no fold's codebook holds a clip
    of the group it evaluates. CMU: the subject (every take of one actor,
    whatever the export); Bandai: dataset and motion (its actors are not
    named per file, so every style of one motion counts as one actor's);
    Perfume: the one take; anything else: the file itself."""
    base = os.path.basename(path)
    m = re.match(r"dataset-(\d)_([a-z-]+)_", base)
    if m:
        return "bandai%s-%s" % (m.group(1), m.group(2))
    if base in ("aachan.bvh", "kashiyuka.bvh", "nocchi.bvh"):
        return "perfume"
    if base == "pirouette.bvh":
        return "cmu5"  # the Daz-friendly CMU pirouette, probably subject 05: kept with subject 05
    m = re.match(r"0*(\d+)_\d+", base)
    if m:
        return "cmu%d" % int(m.group(1))
    return base


def bvh_duration(path):
    frames = frame_time = None
    with open(path, errors="replace") as f:
        for line in f:
            try:
                if line.startswith("Frames:"):
                    frames = int(line.split()[1])
                elif line.startswith("Frame Time:"):
                    frame_time = float(line.split()[2])
                    break
            except (IndexError, ValueError):
                sys.exit("%s: unreadable line %r" % (path, line[:80]))
    if not frames or not frame_time or frames < 0 or frame_time <= 0:
        sys.exit("%s: no Frames / Frame Time header" % path)
    return frames * frame_time


def person_line(clip_id, index, bvh, position, heading, offset, extra, body):
    shirt, pants = CLOTHES[index % len(CLOTHES)]
    height, build = body
    sized = "" if "keep_world" in extra else "height_m: %.2f, " % height
    return ("  - {name: %s, bvh: %s, position: [%.2f, %.2f], heading_deg: %d, time_offset_s: %.2f, %s%s"
            "build: %s, clothing: {shirt: %s, pants: %s}}\n" %
            (clip_id, bvh, position[0], position[1], heading, offset, extra, sized, build, shirt, pants))


def scene_text(name, seed, frames, rig, people):
    r = RIGS[rig]
    return SCENE.format(name=name, seed=seed, frames=frames, people=people, **r)


def clip_person(clip_id, index, frames):
    """The scene's person line, and how many of `frames` (30 fps) the clip
    has from its window on (a clip shorter than the window is played from
    its start, as far as it goes: never looped, whose root jumps back)."""
    path, kind, family, travels = CLIPS[clip_id]
    bvh = os.path.join(ROOT, path)
    duration = bvh_duration(bvh)
    if clip_id in WINDOWS:
        offset, extra = WINDOWS[clip_id]
    else:
        offset, extra = 0.3 * duration, ""
        if duration - offset < frames / 30.0:
            offset = max(0.0, duration - frames / 30.0)
    frames = max(1, min(frames, int((duration - offset) * 30)))
    # Room crossers start in a corner heading across the diagonal; the
    # others stand near the middle, each turned its own way.
    position, heading = ((-1.3, -1.3), 45) if travels else ((0.0, 0.0), (index * 67) % 360)
    if "keep_world" in extra:
        position, heading = (0.0, 0.0), 0
    return person_line(clip_id, index, bvh, position, heading, offset, extra, BODIES[index % len(BODIES)]), frames


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--build", default="build")
    ap.add_argument("--folds", type=int, default=5)
    ap.add_argument("--rigs", default=",".join(RIGS))
    ap.add_argument("--clips", default="", help="comma-separated clip ids (default: all)")
    ap.add_argument("--kinds", default="", help="comma-separated motion kinds (default: all)")
    ap.add_argument("--takes", default=",".join(TAKES), help="multi-person takes ('' for none)")
    ap.add_argument("--frames", type=int, default=60)
    ap.add_argument("--pool", default="default", choices=["default", "small", "cmu", "all"])
    ap.add_argument("--extra-mocap", default=os.path.join(ROOT, "..", "shared", "data", "mocap"),
                    help="with --pool all: more BVH clips for the codebooks (searched recursively)")
    ap.add_argument("--render", default="hull", choices=["hull", "solid"], help="codebook entries (voxcap-codebook)")
    ap.add_argument("--fps", type=int, default=30, help="codebook poses sampled per second of clip")
    ap.add_argument("--codebook-seed", type=int, default=1,
                    help="voxcap-codebook --seed (entries' sub-voxel placement): another seed measures how "
                         "much the figures depend on which equally valid codebook was built")
    ap.add_argument("--json", default="pose_generalization.json")
    ap.add_argument("--pose-args", default="", help="more pose_eval options, space-separated (experiments)")
    ap.add_argument("--cache", default="", help="keep codebooks and pose-stage recordings here (see above)")
    ap.add_argument("--check", action="store_true",
                    help="exit 1 unless every run reported, misses are null and the folds hold nothing out of "
                         "place (a CI smoke test; no accuracy target)")
    args = ap.parse_args()

    pose_eval = os.path.join(args.build, "bench", "pose_eval")
    builder = os.path.join(args.build, "sim", "voxcap-codebook")
    for exe in (pose_eval, builder):
        if not os.access(exe, os.X_OK):
            sys.exit("%s not found: build first (scripts/build.sh)" % exe)
    rigs = [r for r in args.rigs.split(",") if r]
    for r in rigs:
        if r not in RIGS:
            sys.exit("unknown rig %s (expected one of %s)" % (r, ", ".join(RIGS)))
    clips = [c for c in (args.clips.split(",") if args.clips else CLIPS) if c]
    for c in clips:
        if c not in CLIPS:
            sys.exit("unknown clip %s" % c)
    if args.kinds:
        kinds = set(args.kinds.split(","))
        clips = [c for c in clips if CLIPS[c][1] in kinds]
    takes = [t for t in args.takes.split(",") if t]
    for t in takes:
        if t not in TAKES:
            sys.exit("unknown take %s" % t)
    for c in clips + [m for t in takes for m in TAKES[t]]:
        if not os.path.exists(os.path.join(ROOT, CLIPS[c][0])):
            sys.exit("%s: missing clip file %s" % (c, CLIPS[c][0]))

    # The codebook pool and its groups.
    shipped_dirs = [os.path.join(ROOT, "data", "mocap", "cmu")]
    if args.pool != "small":
        more = os.path.join(args.build, "mocap", "cmu-more")
        if not os.path.isdir(more):
            sys.exit("%s not found: build first (scripts/build.sh unpacks data/mocap/cmu-more.tar.xz)" % more)
        shipped_dirs.append(more)
    pool = sorted(os.path.join(d, f) for d in shipped_dirs for f in os.listdir(d) if f.endswith(".bvh"))
    if args.pool in ("cmu", "all"):
        if not os.path.isdir(args.extra_mocap):
            sys.exit("--pool all: %s is not a folder" % args.extra_mocap)
        seen = {os.path.basename(p) for p in pool}
        for d, _, files in sorted(os.walk(args.extra_mocap)):
            for f in sorted(files):
                # `cmu`: only the CMU takes (their terms allow a shipped
                # default), whatever their export.
                # (The Daz pirouette's source is unverified: not CMU's for this.)
                if args.pool == "cmu" and (not group_of(f).startswith("cmu") or f == "pirouette.bvh"):
                    continue
                if f.endswith(".bvh") and f not in seen:
                    seen.add(f)
                    pool.append(os.path.join(d, f))
    # Folds: the evaluated groups in sorted order, round robin. A take's
    # members are evaluated with their own group's fold.
    evaluated = sorted({group_of(CLIPS[c][0]) for c in clips + [m for t in takes for m in TAKES[t]]})
    fold_of = {g: i % args.folds for i, g in enumerate(evaluated)}

    runs = []  # (name, fold, rig, clip ids, scene text)
    for rig in rigs:
        for i, c in enumerate(clips):
            name = "%s-%s" % (c, rig)
            person, frames = clip_person(c, i, args.frames)
            runs.append((name, fold_of[group_of(CLIPS[c][0])], rig, [c],
                         scene_text(name, 100 + i, frames, rig, person)))
        for t in takes:
            members = TAKES[t]
            folds = {fold_of[group_of(CLIPS[m][0])] for m in members}
            if len(folds) != 1:
                sys.exit("take %s spans folds" % t)
            parts = [clip_person(m, list(CLIPS).index(m), args.frames) for m in members]
            people = "".join(p for p, _ in parts)
            name = "%s-%s" % (t, rig)
            runs.append((name, folds.pop(), rig, members,
                         scene_text(name, 300, min(f for _, f in parts), rig, people)))

    results = {}
    codebooks = {}  # fold -> the clip files its codebook was built from
    t_start = time.time()
    builder_hash = None
    if args.cache:
        os.makedirs(args.cache, exist_ok=True)
        with open(builder, "rb") as f:
            builder_hash = hashlib.sha1(f.read()).hexdigest()
    with tempfile.TemporaryDirectory(prefix="voxcap_posegen_") as tmp:
        for fold in range(args.folds):
            fold_runs = [r for r in runs if r[1] == fold]
            if not fold_runs:
                continue
            held = {g for g, f in fold_of.items() if f == fold}
            inputs = [p for p in pool if group_of(p) not in held]
            cb = os.path.join(tmp, "fold%d.vxcb" % fold)
            build_args = inputs + ["--render", args.render, "--fps", str(args.fps)]
            if args.codebook_seed != 1:  # the default keeps the cache keys of earlier runs
                build_args += ["--seed", str(args.codebook_seed)]
            if args.cache:
                key = hashlib.sha1("\n".join([builder_hash] + build_args).encode()).hexdigest()[:16]
                cb = os.path.join(args.cache, "codebook-%s.vxcb" % key)
            print("fold %d: codebook from %d of %d pool clips (held out: %s) ..." %
                  (fold, len(inputs), len(pool), ", ".join(sorted(held))), file=sys.stderr, flush=True)
            if not inputs:
                sys.exit("fold %d: nothing left for the codebook" % fold)
            codebooks[fold] = sorted(os.path.relpath(p, ROOT) for p in inputs)
            if not os.path.exists(cb):
                b = subprocess.run([builder, "build"] + build_args + ["-o", cb + ".part"],
                                   stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
                if b.returncode != 0:
                    sys.exit("fold %d: codebook build failed:\n%s" % (fold, b.stdout[-2000:]))
                os.replace(cb + ".part", cb)
                if os.path.exists(cb + ".part.hnsw"):  # the index beside it
                    os.replace(cb + ".part.hnsw", cb + ".hnsw")
            for name, _, rig, members, text in fold_runs:
                scene = os.path.join(tmp, name + ".yaml")
                with open(scene, "w") as f:
                    f.write(text)
                print("  %-34s ..." % name, end=" ", flush=True, file=sys.stderr)
                t0 = time.time()
                command = [pose_eval, "--codebook", cb, scene]
                if args.cache:
                    rec = os.path.join(args.cache, "%s-%s.vxpr" % (name, hashlib.sha1(text.encode()).hexdigest()[:12]))
                    command = ([pose_eval, "--codebook", cb, "--replay", rec] if os.path.exists(rec) else
                               [pose_eval, "--codebook", cb, "--record", rec, scene])
                command += args.pose_args.split()
                run = subprocess.run(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
                cell = {"run": name, "rig": rig, "clips": members, "fold": fold,
                        "kind": CLIPS[members[0]][1] if len(members) == 1 else "take",
                        "family": CLIPS[members[0]][2] if len(members) == 1 else "perfume",
                        "seconds": round(time.time() - t0, 1)}
                if args.cache:
                    cell["recording"] = rec
                    cell["codebook"] = cb
                if run.returncode != 0:
                    cell["error"] = (run.stderr or run.stdout)[-2000:]
                    print("FAILED", file=sys.stderr)
                else:
                    rep = json.loads(run.stdout.strip().splitlines()[-1])
                    ref = rep.get("refined") or {}
                    cell.update({
                        "mpjpe_mm": ref.get("mpjpe_mm"),
                        "wrist_mm": ref.get("wrist_mm"),
                        "pck100": ref.get("pck100"),
                        "codebook_only_mpjpe_mm": (rep.get("codebook_only") or {}).get("mpjpe_mm"),
                        "max_joint_jump_m": rep.get("max_joint_jump_m"),
                        "max_joint_jump_at": rep.get("max_joint_jump_at"),
                        "truth_max_joint_jump_m": rep.get("truth_max_joint_jump_m"),
                        # Over joints with confidence >= 0.5 in both frames.
                        "max_confident_joint_jump_m": rep.get("max_confident_joint_jump_m"),
                        "swaps": (rep.get("left_right_swapped_arms") or 0) + (rep.get("left_right_swapped_legs") or 0),
                        "poses_fraction": rep.get("poses_fraction"),
                        "poses_fraction_after_birth": rep.get("poses_fraction_after_birth"),
                        "poses": rep.get("poses"), "truth_poses": rep.get("truth_poses"),
                        "missing_poses": rep.get("missing_poses"),
                        "bone_length_ratio": rep.get("bone_length_ratio"),
                        "confidently_wrong_share": rep.get("confidently_wrong_share"),
                        "confident_error_mm": rep.get("confident_error_mm"),
                        "unconfident_error_mm": rep.get("unconfident_error_mm"),
                        "unconfident_share": rep.get("unconfident_share"),
                    })
                    m = cell["mpjpe_mm"]
                    print("MPJPE %s, wrists %s, PCK %s, poses %s (%.0f s)" %
                          (fmt(m, "%.1f mm"), fmt(cell["wrist_mm"], "%.0f mm"), fmt(cell["pck100"], "%.2f"),
                           fmt(cell["poses_fraction"], "%.2f"), cell["seconds"]), file=sys.stderr)
                results[name] = cell
    cells = [results[r[0]] for r in runs if r[0] in results]
    summary = summarise(cells, rigs, takes)
    with open(args.json, "w") as f:
        json.dump({"frames": args.frames, "folds": args.folds, "pool": args.pool, "render": args.render,
                   "codebook_seed": args.codebook_seed,
                   "fps": args.fps, "groups": fold_of, "codebook_clips": codebooks,
                   "seconds": round(time.time() - t_start),
                   "summary": summary, "cells": cells}, f, indent=1)
    print_tables(cells, rigs, summary)
    print("report: %s" % args.json)
    if args.check:
        problems = []
        for c in cells:
            if "error" in c:
                problems.append("%s: %s" % (c["run"], c["error"]))
                continue
            # A miss is null, never a score.
            if not c.get("poses") and c.get("mpjpe_mm") is not None:
                problems.append("%s: no pose, yet MPJPE %s" % (c["run"], c["mpjpe_mm"]))
            # No fold's codebook holds a clip of a group it evaluates.
            held = {group_of(CLIPS[m][0]) for m in c["clips"]}
            leaked = [p for p in codebooks.get(c["fold"], []) if group_of(p) in held]
            if leaked:
                problems.append("%s: its fold's codebook holds %s" % (c["run"], ", ".join(leaked)))
        if len(cells) != len(runs):
            problems.append("%d of %d runs reported" % (len(cells), len(runs)))
        # A rig with a missed clip has no mean (and no worst): never one
        # taken over the clips that were found.
        for rig, s in summary.items():
            if s["failed"] and (s.get("mean_mpjpe_mm") is not None or s.get("worst_mpjpe_mm") is not None):
                problems.append("%s: %d clips without a pose, yet a mean or worst MPJPE" % (rig, len(s["failed"])))
        for p in problems:
            print(p, file=sys.stderr)
        if problems:
            sys.exit(1)


def fmt(v, spec):
    return "null" if v is None else spec % v


def summarise(cells, rigs, takes):
    """Per rig: median and worst over single-person clips (a clip with no
    pose counts as the worst: its MPJPE is null and it is counted as a
    failure), wrists, PCK, the largest jump, swaps, poses; takes against
    their members alone."""
    out = {}
    for rig in rigs:
        single = [c for c in cells if c["rig"] == rig and c["kind"] != "take"]
        scored = [c for c in single if c.get("mpjpe_mm") is not None]
        failed = [c["run"] for c in single if c.get("mpjpe_mm") is None]
        s = {"clips": len(single), "failed": failed}
        if scored:
            mp = [c["mpjpe_mm"] for c in scored]
            # Medians over every clip, a miss counted as the worst (an
            # infinite error, a PCK of 0): null when the middle is a miss.
            def median_with_misses(values, worst):
                m = statistics.median(list(values) + [worst] * len(failed))
                return None if math.isinf(m) else m
            s["median_mpjpe_mm"] = median_with_misses(mp, math.inf)
            # Steadier than the median between equally valid codebooks
            # (docs/pose.md); null when a clip has no pose, never a mean
            # over the clips that happened to be found.
            s["mean_mpjpe_mm"] = None if failed else statistics.mean(mp)
            s["worst_mpjpe_mm"] = None if failed else max(mp)
            s["worst_clip"] = failed[0] if failed else max(scored, key=lambda c: c["mpjpe_mm"])["run"]
            s["median_wrist_mm"] = median_with_misses((c["wrist_mm"] for c in scored), math.inf)
            s["median_pck100"] = median_with_misses((c["pck100"] for c in scored), 0.0)
            s["max_joint_jump_m"] = max(c["max_joint_jump_m"] or 0 for c in scored)
            confident = [c.get("max_confident_joint_jump_m") for c in scored]
            s["max_confident_joint_jump_m"] = (None if not confident or None in confident
                                               else max(confident))
            s["clips_with_swaps"] = sum(1 for c in scored if c["swaps"])
            s["clips_under_98pct_poses"] = sum(1 for c in single
                                               if (c.get("poses_fraction_after_birth") or 0) < 0.98)
        for t in takes:
            take = next((c for c in cells if c["rig"] == rig and c["run"].startswith(t + "-")), None)
            alone = [c for c in single if c["clips"][0] in TAKES[t]]
            if take and take.get("mpjpe_mm") is not None and alone and all(a.get("mpjpe_mm") for a in alone):
                s[t + "_ratio_to_alone"] = take["mpjpe_mm"] / statistics.mean(a["mpjpe_mm"] for a in alone)
            else:
                s[t + "_ratio_to_alone"] = None
        out[rig] = s
    return out


def print_tables(cells, rigs, summary):
    for rig in rigs:
        print("\n### %s\n" % rig)
        print("| clip | kind | family | MPJPE | wrists | PCK@100 | largest jump | swaps | poses once born |")
        print("|---|---|---|---|---|---|---|---|---|")
        for c in cells:
            if c["rig"] != rig:
                continue
            if "error" in c:
                print("| %s | %s | %s | error | | | | | |" % ("+".join(c["clips"]), c["kind"], c["family"]))
                continue
            print("| %s | %s | %s | %s | %s | %s | %s | %d | %s |" % (
                "+".join(c["clips"]), c["kind"], c["family"], fmt(c["mpjpe_mm"], "%.1f mm"),
                fmt(c["wrist_mm"], "%.0f mm"), fmt(c["pck100"], "%.2f"), fmt(c["max_joint_jump_m"], "%.2f m"),
                c["swaps"], fmt(c.get("poses_fraction_after_birth"), "%.2f")))
        s = summary[rig]
        print("\nmedian MPJPE %s, mean %s, worst %s (%s), wrists median %s, PCK@100 median %s, largest jump %s "
              "(of confident joints %s), clips with swaps %s, clips under 98 %% poses once born %s, "
              "no pose at all: %s" % (
                  fmt(s.get("median_mpjpe_mm"), "%.1f mm"), fmt(s.get("mean_mpjpe_mm"), "%.1f mm"),
                  fmt(s.get("worst_mpjpe_mm"), "%.1f mm"),
                  s.get("worst_clip"), fmt(s.get("median_wrist_mm"), "%.0f mm"), fmt(s.get("median_pck100"), "%.2f"),
                  fmt(s.get("max_joint_jump_m"), "%.2f m"), fmt(s.get("max_confident_joint_jump_m"), "%.2f m"),
                  s.get("clips_with_swaps"),
                  s.get("clips_under_98pct_poses"), ", ".join(s["failed"]) or "none"))


if __name__ == "__main__":
    main()
