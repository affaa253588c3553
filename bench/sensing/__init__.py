"""Sensing: what the cameras see of the world and what the tracker is handed.

``cameras`` (the rig and its seeded calibration error), ``render`` (Mitsuba silhouettes and
part maps), ``silhouettes`` (the noise model between renderer and tracker), ``capture`` (render,
silhouettes, carve, voxel truth per frame, and their files), ``geom_voxels`` and
``voxel_truth`` (the true part of each voxel, from the geoms in 3D).
"""
