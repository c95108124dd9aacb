# Monocular 3-D stand-in for MonoGRNet built from REAL RRC 2-D car detections (SPEC §5; results are
# labelled "mono3d from RRC 2D", never MonoGRNet). Every other key keeps its fitted default.
defaults:
  - /schema/detector/mono3d@_here_
  - _self_
name: mono3d
path: ${dataset.root}/detections/rrc_2d_car   # folder of NNNN.txt: frame,x1,y1,x2,y2,score
# detector.oracle=range|range_heading (diagnostic only: true range / heading of matched boxes from these labels)
label_path: ${dataset.root}/training/label_02
