# Labeling: one person walks in from outside the volume and stops, another
# walks out of it; a third appears in the room for 1.7 s.
name: label_enter_leave
seed: 24
fps: 30
frames: 120
background_frames: 12
rig:
  ring: {cameras: 8, radius_m: 4.2, height_m: 2.6, target: [0, 0, 0.9], width: 640, height: 480,
         hfov_deg: 68, distortion: [-0.12, 0.03, 0, 0, 0], yaw_jitter_deg: 2}
volume: {min_corner: [-2.1, -2.1, 0], voxel_size_m: 0.035, dims: [120, 120, 56]}
people:
  - {name: comer, bvh: mocap/cmu/002_01.bvh, position: [-3.3, 0.6], heading_deg: -11, height_m: 1.75,
     clothing: {shirt: [0.75, 0.18, 0.15], pants: [0.15, 0.18, 0.35]}}
  - {name: goer, bvh: mocap/cmu/002_01.bvh, position: [0.2, -0.7], heading_deg: -11, height_m: 1.7,
     build: heavy, clothing: {shirt: [0.2, 0.6, 0.3], pants: [0.3, 0.3, 0.3]}}
  - {name: visitor, bvh: mocap/cmu/131_03.bvh, position: [0.3, 1.2], height_m: 1.6, present: [0.8, 2.5],
     clothing: {shirt: [0.9, 0.8, 0.2], pants: [0.2, 0.2, 0.2]}}
lighting: {drift: 0.25, period_s: 3.0}
shadows: {strength: 0.45, softness_m: 0.25}
noise_sigma: 3
jpeg_quality: 85
