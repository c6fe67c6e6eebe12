"""Motion synthesis: BVH in, gait cycles, registration, PCA gait space, exaggeration, BVH out.

Knows motion and maths only; nothing here opens a window.

The names below are loaded when first used (PEP 562): a command that only reads a built set or a
results folder (run_session, analyze) does not pay for scipy.signal, numba and the downloader at
start-up, which it would in every process a session or a test starts.
"""
from __future__ import annotations

from core.lazy import exports
from core.provenance import VERSION as __version__

# name -> the submodule that defines it
_WHERE = {
    "BVHError": "bvh", "bvh_files": "bvh", "read_bvh": "bvh", "read_bvh_folder": "bvh", "write_bvh": "bvh",
    "demo_walkers": "demo", "Capture": "figure", "to_figure": "figure", "GaitCycleError": "gait_events",
    "CaptureError": "joint_map", "JointMapError": "joint_map", "read_joint_map": "joint_map", "Motion": "motion",
    "Pose": "pose", "Skeleton": "skeleton", "GaitSpace": "space", "PreparedWalk": "preparation",
    "Synthesis": "exaggeration",
    "StrideFit": "timing",
}

__all__, __getattr__, __dir__ = exports(__name__, _WHERE, modules=("datasets",))
__all__ += ["__version__"]
