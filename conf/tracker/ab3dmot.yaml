# AB3DMOT (Weng et al.), reimplemented (SPEC §3). preset 2019 = what the paper compared against.
defaults:
  - /schema/tracker/ab3dmot@_here_
  - _self_
name: ab3dmot
preset: "2019"              # 2019 | 2022; every key below left null takes the preset's value
