# Saved PointRCNN car detections (SPEC §1.3-1.4). Real detections: AB3DMOT's PointRCNN outputs.
# Every key not set below keeps its default: PointRCNNParams in plugins/detectors/pointrcnn.py (one place;
# tests/cli/test_option_yamls.py fails if a key here repeats it). `python run.py --cfg job` prints the composed config.
defaults:
  - /schema/detector/pointrcnn@_here_
  - _self_
name: pointrcnn
path: ${dataset.root}/detections/pointrcnn   # a folder: NNNN.txt (AB3DMOT csv) or KITTI-object per-frame files
