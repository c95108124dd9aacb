# AB3DMOT (Weng et al.), reimplemented (SPEC §3). preset 2019 = what the paper compared against.
# Every key not set here keeps its default (preset 2019, what the paper compared against; preset=2022 for the
# 2022 release): the AB3DMOT params in plugins/trackers/ab3dmot.py. `python run.py tracker=ab3dmot --cfg job` prints it all.
defaults:
  - /schema/tracker/ab3dmot@_here_
  - _self_
name: ab3dmot
