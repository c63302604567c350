# Labeling: four people on two crossing corridors (along x at y = 0, along y
# at x = 1.2); each pair passes shoulder to shoulder, the second pair where
# the first pair's corridor crosses theirs, and the first pair then crosses
# the second corridor behind them.
name: label_cross_four
seed: 23
fps: 30
frames: 84
background_frames: 12
rig:
  ring: {cameras: 8, radius_m: 4.2, height_m: 2.6, target: [0, 0, 0.9], width: 640, height: 480,
         hfov_deg: 68, distortion: [-0.12, 0.03, 0, 0, 0], yaw_jitter_deg: 2}
volume: {min_corner: [-2.1, -2.1, 0], voxel_size_m: 0.035, dims: [120, 120, 56]}
people:
  # Headings are 11 degrees off the corridor: the clip itself drifts by that
  # much from its initial facing, so these walk straight along the corridors.
  - {name: east, bvh: mocap/cmu/002_01.bvh, position: [-1.75, -0.16], heading_deg: -11, height_m: 1.78,
     clothing: {shirt: [0.75, 0.18, 0.15], pants: [0.15, 0.18, 0.35]}}
  - {name: west, bvh: mocap/cmu/002_01.bvh, position: [1.7, 0.16], heading_deg: 169, height_m: 1.68,
     time_offset_s: 0.1, build: heavy, clothing: {shirt: [0.2, 0.6, 0.3], pants: [0.3, 0.3, 0.3]}}
  - {name: north, bvh: mocap/cmu/002_01.bvh, position: [1.0, -1.9], heading_deg: 79, height_m: 1.62,
     speed: 0.9, build: slim, clothing: {shirt: [0.9, 0.8, 0.2], pants: [0.2, 0.2, 0.2]}}
  - {name: south, bvh: mocap/cmu/002_01.bvh, position: [1.42, 1.8], heading_deg: 259, height_m: 1.72,
     time_offset_s: 0.2, speed: 0.95, clothing: {shirt: [0.25, 0.3, 0.75], pants: [0.5, 0.45, 0.35]}}
lighting: {drift: 0.25, period_s: 3.0}
shadows: {strength: 0.45, softness_m: 0.25}
noise_sigma: 3
jpeg_quality: 85
