"""VoxelJones: the authors' lightweight lidar car detector (SPEC §4), as a PersistBench plugin."""
