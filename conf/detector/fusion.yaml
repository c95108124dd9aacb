# Camera 3-D detector + 6-laser sparse lidar (paper "Detector Fusion", SPEC §5). One batch per
# sensor: PDFMHT runs one update for the camera and one per laser. With no real lidar under
# dataset.root the lasers come from the SIMULATED stand-in (results say so).
defaults:
  - /schema/detector/fusion@_here_
  - _self_
name: fusion
camera: mono3d              # mono3d (embedded stand-in from real RRC 2-D boxes) | monogrnet (set camera_params.path)
camera_params:
  path: ${dataset.root}/detections/rrc_2d_car   # for camera=monogrnet: your folder of MonoGRNet outputs
  ground: flat              # image-only camera, as in the camera-only row: the lasers must earn the gain
lidar_params: {}            # sparse_lidar keys, e.g. {rings: [1, 6, 11, 16, 21, 26]}
