# The demo scene: two people walking past each other in an 8-camera VGA studio.
# Format: docs/scene-format.md.
name: two_people
seed: 7
fps: 30
frames: 90
background_frames: 20
rig:
  ring:
    cameras: 8
    radius_m: 4.2
    height_m: 2.6
    target: [0, 0, 0.9]
    width: 640
    height: 480
    hfov_deg: 68
    distortion: [-0.12, 0.03, 0.0, 0.0, 0.0]
    yaw_jitter_deg: 2
volume:
  min_corner: [-2.0, -2.0, 0.0]
  voxel_size_m: 0.03
  dims: [134, 134, 70]
people:
  - name: walker
    bvh: mocap/cmu/131_01.bvh      # CMU 131_01: start, walk, stop
    position: [-1.3, -0.4]
    heading_deg: 10
    time_offset_s: 1.0
    height_m: 1.78
    build: average
    clothing: {shirt: [0.75, 0.18, 0.15], pants: [0.15, 0.18, 0.35]}
  - name: runner
    bvh: mocap/cmu/002_01.bvh      # CMU 02_01: walk (iClone rig)
    position: [1.2, 0.6]
    heading_deg: 200
    height_m: 1.66
    build: slim
    clothing: {shirt: [0.2, 0.6, 0.3], pants: [0.55, 0.5, 0.4], long_sleeves: true}
lighting: {drift: 0.25, period_s: 3.0, direction: [0.35, 0.25, -1.0], ambient: 0.45}
shadows: {strength: 0.45, softness_m: 0.25}
noise_sigma: 3
jpeg_quality: 85
