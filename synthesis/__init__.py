"""Motion synthesis: BVH in, gait cycles, registration, PCA gait space, exaggeration, BVH out.

Knows motion and maths only; nothing here opens a window.
"""
__version__ = "0.5.0"

from . import datasets
from .bvh import BVHError, bvh_files, read_bvh, read_bvh_folder, write_bvh
from .demo import demo_walkers
from .figure import Capture, to_figure
from .gait_events import GaitCycleError
from .joint_map import CaptureError, JointMapError, read_joint_map
from .motion import Motion
from .pose import Pose
from .skeleton import Skeleton
from .space import GaitSpace, PreparedWalk, Synthesis
from .timing import StrideFit

__all__ = ["BVHError", "Capture", "CaptureError", "GaitCycleError", "GaitSpace", "JointMapError", "Motion", "Pose",
           "PreparedWalk", "Skeleton", "StrideFit", "Synthesis", "bvh_files", "datasets", "demo_walkers", "read_bvh",
           "read_bvh_folder", "read_joint_map", "to_figure", "write_bvh", "__version__"]
