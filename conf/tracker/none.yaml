# No tracking: each frame's detections reported with fresh ids (the honest baseline).
defaults:
  - /schema/tracker/none@_here_
  - _self_
name: none
