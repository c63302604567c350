# Pose: walking up to someone and shaking hands (CMU 18_01, subject A alone;
# held out of the evaluation codebooks).
name: pose_handshake
seed: 33
fps: 30
frames: 150
background_frames: 12
rig:
  ring: {cameras: 8, radius_m: 4.2, height_m: 2.6, target: [0, 0, 0.9], width: 640, height: 480,
         hfov_deg: 68, distortion: [-0.12, 0.03, 0, 0, 0], yaw_jitter_deg: 2}
volume: {min_corner: [-2.1, -2.1, 0], voxel_size_m: 0.03, dims: [140, 140, 66]}
people:
  - {name: greeter, bvh: mocap/cmu/18_01.bvh, position: [-1.2, -0.2], heading_deg: 10, height_m: 1.80,
     build: heavy, clothing: {shirt: [0.75, 0.7, 0.2], pants: [0.15, 0.18, 0.35], long_sleeves: true}}
lighting: {drift: 0.25, period_s: 3.0}
shadows: {strength: 0.45, softness_m: 0.25}
noise_sigma: 3
jpeg_quality: 85
