"""Lidar: point-cloud geometry (BEV transform, laser rings), ground planes and occlusion (SPEC §1.6)."""
