# PDFMHT (Motro & Ghosh 2019), SPEC §1. Defaults are the authors' final (v2) values.
# Ablations of the paper's Table II: genuity=false (w/o genuity), detectability=false (w/o detectability).
# Every key not set below keeps its default: PDFMHTParams in plugins/trackers/pdfmht/params.py (one place;
# tests/cli/test_option_yamls.py fails if a key here repeats it). `python run.py --cfg job` prints the composed config.
defaults:
  - /schema/tracker/pdfmht@_here_
  - _self_
name: pdfmht
