"""PersistBench: compare vehicle multi-object trackers and 3D detectors on KITTI tracking.

The package is organised as in ``DESIGN.md``: typed per-frame records (:mod:`framework.types`),
KITTI readers (:mod:`framework.kitti`), geometry kernels (:mod:`framework.geometry`), the plugin
contract (:mod:`framework.api`; discovery in :mod:`framework.plugins`), the runner, the paper's
evaluation (:mod:`framework.evaluation`) and reports (:mod:`framework.reports`).
"""

__version__ = "0.1.0"
