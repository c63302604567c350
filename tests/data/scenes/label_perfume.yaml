# Labeling: the Perfume three-dancer take (real three-person mocap sharing one
# world frame), 7 s around the dancers' closest approach (hips 0.43 m apart at
# clip time 38.9 s). Test-only data: tests/data/mocap/README.md.
name: label_perfume
seed: 21
fps: 30
frames: 210
background_frames: 12
rig:
  ring: {cameras: 8, radius_m: 4.4, height_m: 2.6, target: [0, 0, 0.9], width: 640, height: 480,
         hfov_deg: 70, distortion: [-0.12, 0.03, 0, 0, 0], yaw_jitter_deg: 2}
volume: {min_corner: [-2.45, -2.45, 0], voxel_size_m: 0.035, dims: [140, 140, 56]}
people:
  - {name: aachan, bvh: ../mocap/aachan.bvh, keep_world: true, time_offset_s: 35.0,
     clothing: {shirt: [0.75, 0.2, 0.2], pants: [0.15, 0.15, 0.2]}}
  - {name: kashiyuka, bvh: ../mocap/kashiyuka.bvh, keep_world: true, time_offset_s: 35.0, build: slim,
     clothing: {shirt: [0.2, 0.55, 0.3], pants: [0.2, 0.2, 0.45]}}
  - {name: nocchi, bvh: ../mocap/nocchi.bvh, keep_world: true, time_offset_s: 35.0,
     clothing: {shirt: [0.25, 0.3, 0.7], pants: [0.5, 0.45, 0.35]}}
lighting: {drift: 0.25, period_s: 3.0}
shadows: {strength: 0.45, softness_m: 0.25}
noise_sigma: 3
jpeg_quality: 85
