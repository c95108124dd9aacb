# @package _global_
# Paper Table II row "PointRCNN / w/o Genuity". Data: real PointRCNN detections.
# The tracker ignores detections with probability <= 0.15 (tracker.no_genuity_min_probability, the
# authors' note; the other rows keep the detector's own 0.03), hence the name. The same cut on every row of
# the block, chosen on scenes 10-20: the <block>-cutoff_* rows of python run.py mode=tune.
# Equivalent command line: python run.py detector=pointrcnn tracker=pdfmht tracker.genuity=false
defaults:
  - override /detector: pointrcnn
  - override /tracker: pdfmht
tracker:
  genuity: false
row:
  name: pointrcnn-wo_genuity
  paper_row: "PointRCNN / w/o Genuity, cutoff 0.15 (authors' note)"
  data: "real PointRCNN detections"
