# A real recording as a voxcap dataset: one video per camera plus a rig file.
# The rig is the four cam*/config.xml calibrations converted to metres with
#   voxcap-studio import-rig --out rig.yaml --translation-unit-m 0.001 \
#       --width 644 --height 486 cam1/config.xml cam2/config.xml cam3/config.xml cam4/config.xml
voxcap_dataset_version: 1
kind: video
name: uu-infomcv-4cam-1person
fps: 25          # the containers disagree (25 vs 50); the frame index is the clock
rig: rig.yaml
views:
  - {name: cam1, video: cam1/video.avi, background: cam1/background.avi}
  - {name: cam2, video: cam2/video.avi, background: cam2/background.avi}
  - {name: cam3, video: cam3/video.avi, background: cam3/background.avi}
  - {name: cam4, video: cam4/video.avi, background: cam4/background.avi}
