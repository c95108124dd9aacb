# Camera 3-D detector + 6-laser sparse lidar (paper "Detector Fusion", SPEC §5). One batch per
# sensor: PDFMHT runs one update for the camera and one per laser. With no real lidar under
# dataset.root the lasers come from the SIMULATED stand-in (results say so).
# Every key not set below keeps its default: the fusion params in plugins/detectors/fusion.py (one place;
# tests/cli/test_option_yamls.py fails if a key here repeats it). `python run.py detector=fusion --cfg job` prints it all.
defaults:
  - /schema/detector/fusion@_here_
  - _self_
name: fusion
camera_params:
  path: ${dataset.root}/detections/rrc_2d_car   # for camera=monogrnet: your folder of MonoGRNet outputs
  ground: flat              # image-only camera, as in the camera-only row: the lasers must earn the gain
