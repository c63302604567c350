# Pose: a modern dance solo with turns, kicks and raised arms (CMU 05_20;
# held out of the evaluation codebooks).
name: pose_dance
seed: 32
fps: 30
frames: 150
background_frames: 12
rig:
  ring: {cameras: 8, radius_m: 4.2, height_m: 2.6, target: [0, 0, 0.9], width: 640, height: 480,
         hfov_deg: 68, distortion: [-0.12, 0.03, 0, 0, 0], yaw_jitter_deg: 2}
volume: {min_corner: [-2.1, -2.1, 0], voxel_size_m: 0.03, dims: [140, 140, 70]}
people:
  - {name: dancer, bvh: mocap/cmu/05_20-mb.bvh, position: [-0.3, 0.2], heading_deg: 0, height_m: 1.70,
     time_offset_s: 1.0, build: slim, clothing: {shirt: [0.2, 0.6, 0.3], pants: [0.3, 0.3, 0.3]}}
lighting: {drift: 0.25, period_s: 3.0}
shadows: {strength: 0.45, softness_m: 0.25}
noise_sigma: 3
jpeg_quality: 85
