# Labeling: a person walks past (brushing) a seated one. The seated person is
# CMU 01_08's sitting part (on playground equipment 1.7 m up, lowered 1.0 m to
# a bar-stool seat; no seat is drawn), swinging the legs.
name: label_walk_past_seated
seed: 25
fps: 30
frames: 105
background_frames: 12
rig:
  ring: {cameras: 8, radius_m: 4.2, height_m: 2.6, target: [0, 0, 0.9], width: 640, height: 480,
         hfov_deg: 68, distortion: [-0.12, 0.03, 0, 0, 0], yaw_jitter_deg: 2}
volume: {min_corner: [-2.1, -2.1, 0], voxel_size_m: 0.035, dims: [120, 120, 56]}
people:
  - {name: seated, bvh: ../mocap/001_08.bvh, position: [0.3, 0.38], heading_deg: 90, time_offset_s: 11.5,
     elevation_m: -1.0, height_m: 1.7, clothing: {shirt: [0.25, 0.3, 0.75], pants: [0.5, 0.45, 0.35]}}
  - {name: walker, bvh: mocap/cmu/002_01.bvh, position: [-1.75, 0.0], heading_deg: -11, height_m: 1.75,
     clothing: {shirt: [0.75, 0.18, 0.15], pants: [0.15, 0.18, 0.35]}}
lighting: {drift: 0.25, period_s: 3.0}
shadows: {strength: 0.45, softness_m: 0.25}
noise_sigma: 3
jpeg_quality: 85
