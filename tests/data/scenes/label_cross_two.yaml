# Labeling: two people walk towards each other on parallel lines ~0.4 m
# apart and pass shoulder to shoulder (CMU 02_01 walk, 1.25 m/s).
name: label_cross_two
seed: 22
fps: 30
frames: 84
background_frames: 12
rig:
  ring: {cameras: 8, radius_m: 4.2, height_m: 2.6, target: [0, 0, 0.9], width: 640, height: 480,
         hfov_deg: 68, distortion: [-0.12, 0.03, 0, 0, 0], yaw_jitter_deg: 2}
volume: {min_corner: [-2.1, -2.1, 0], voxel_size_m: 0.035, dims: [120, 120, 56]}
people:
  - {name: east, bvh: mocap/cmu/002_01.bvh, position: [-1.75, -0.16], heading_deg: -11, height_m: 1.78,
     clothing: {shirt: [0.75, 0.18, 0.15], pants: [0.15, 0.18, 0.35]}}
  - {name: west, bvh: mocap/cmu/002_01.bvh, position: [1.7, 0.16], heading_deg: 169, height_m: 1.68,
     time_offset_s: 0.1, build: heavy, clothing: {shirt: [0.2, 0.6, 0.3], pants: [0.3, 0.3, 0.3]}}
lighting: {drift: 0.25, period_s: 3.0}
shadows: {strength: 0.45, softness_m: 0.25}
noise_sigma: 3
jpeg_quality: 85
