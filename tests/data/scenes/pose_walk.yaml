# Pose: one person walking across the studio (CMU 02_01, iClone re-export;
# held out of the evaluation codebooks).
name: pose_walk
seed: 31
fps: 30
frames: 80
background_frames: 12
rig:
  ring: {cameras: 8, radius_m: 4.2, height_m: 2.6, target: [0, 0, 0.9], width: 640, height: 480,
         hfov_deg: 68, distortion: [-0.12, 0.03, 0, 0, 0], yaw_jitter_deg: 2}
volume: {min_corner: [-2.1, -2.1, 0], voxel_size_m: 0.03, dims: [140, 140, 66]}
people:
  - {name: walker, bvh: mocap/cmu/002_01.bvh, position: [-1.6, -0.3], heading_deg: 20, height_m: 1.76,
     clothing: {shirt: [0.75, 0.18, 0.15], pants: [0.15, 0.18, 0.35]}}
lighting: {drift: 0.25, period_s: 3.0}
shadows: {strength: 0.45, softness_m: 0.25}
noise_sigma: 3
jpeg_quality: 85
