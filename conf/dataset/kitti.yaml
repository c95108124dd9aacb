# A standard KITTI tracking tree: <root>/training/{label_02,calib,poses|oxts,velodyne}/ .
# The default is the embedded copy (data/kitti, real KITTI labels, calib and ego poses of all 21
# training sequences). Point root at a full KITTI download to use it instead.
root: ${pb_data:kitti}
# paper = the paper's 10 scenes with its frame ranges (SPEC §2.1); all = every sequence present;
# or a list: [0, 3] (whole sequences) or ["1:181-447"] (sequence 1, frames 181..446).
scenes: paper
# Lidar sweeps for detectors and trackers that use them: real reads training/velodyne/NNNN/NNNNNN.bin under root;
# simulated uses the HDL-64E simulator (a STAND-IN: KITTI tracking lidar is not embedded), cached in lidar_cache;
# none gives no sweeps; auto = real when root has training/velodyne, else simulated if the detector or tracker
# needs lidar (said in one line), else none.
lidar: auto
lidar_cache: ${results_dir}/cache/lidar   # shared by every run: a sweep is simulated once
# Detections of slow detectors that declare themselves cacheable (VoxelJones in full mode, the fusion), per
# scene, keyed by the code, the detector's settings and every input: runs of one detector under several
# trackers compute them once. "" turns it off.
detection_cache: ${results_dir}/cache/detections
