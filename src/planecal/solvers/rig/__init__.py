"""Multi-camera rig calibration from views of a planar target (Ueshiba & Tomita 2003).

Pipeline of :func:`calibrate_rig` (docs/methods/factorization.md):

1. **Homographies** of every (camera, board pose) view: normalised DLT + robust LM.
2. **Visibility graph** cameras x frames (a frame = a board pose, identified by the view name
   in every camera). It must be connected.
3. **Initialisation** (``method="factorization"``, the paper's L-proposed):

   a. the largest *complete block* (a set of >= 2 cameras and the >= 3 frames all of them see,
      maximising the number of homographies ``|cameras| x |frames|``; exhaustive over camera
      subsets up to 12 cameras, greedy beyond) is factorised by
      :func:`planecal.solvers.factorization.factorize_homographies` (rank-4 SVD of the rescaled
      measurement matrix, metric upgrade);
   b. **growth**: repeatedly (i) every frame seen by a calibrated camera gets its pose from the
      plane-pose formula (docs/methods/baselines.md §B2) with that camera's K, averaged over the calibrated
      cameras that see it; (ii) every uncalibrated camera seeing known frames is calibrated by
      the better (lower reprojection RMS on those frames) of: *resection from known planes*
      (linear DLT of ``P`` from ``H_j ~ P A_j``, ``A_j`` the 4x3 plane matrix, >= 2 known frames),
      and *Zhang's closed form on its own views* (>= 3 views) followed by B2 pose averaging over
      the known frames;
   c. **fallback**: if the factorisation fails (non-positive-definite IAC of near-parallel
      poses, no complete block of >= 2 cameras, singular upgrade), the growth starts instead from
      a single camera calibrated by Zhang's closed form (per-camera Zhang + plane-pose chaining);
      the result records it in ``init["fallback"]``.

   ``method="smz"``: the baseline of :mod:`planecal.solvers.smz` (per camera Zhang + bundle, B2
   relative poses along a maximum spanning tree).

   A rig with a wide-angle camera (``family == "wide"``: no homographies of raw fisheye points)
   is started camera by camera instead, with either method: each camera calibrated alone by
   :func:`~planecal.solvers.single.calibrate` (its own model's initialisation,
   docs/methods/wide_angle.md), relative poses averaged along a maximum spanning tree
   (:func:`_initialize_per_camera`).
4. **Joint refinement** (NL-proposed, eq. 16): :class:`~planecal.solvers.bundle.BundleProblem`
   with every camera's intrinsics (model options as in :func:`~planecal.solvers.single.calibrate`,
   skew and aspect free by default as in the paper), all camera poses ``cam_from_ref`` except the
   reference (gauge), all board poses ``ref_from_board`` (Schur-eliminated), optional board-point
   refinement, robust loss; standard deviations from ``sigma0^2 (J^T J)^-1``.

Frames: ``X_cam = R X_ref + t`` (``cam_from_ref``); the reference camera's frame is the rig
frame. Board poses ``ref_from_board``. Lengths in board units (e.g. mm), pixels with the centre
of the top-left pixel at (0, 0).

Modules: :mod:`.data` (observations matched into frames, homographies, visibility graph,
per-camera options), :mod:`.initialise` (the starts), :mod:`.refine` (the joint bundle),
:mod:`.results` (:class:`RigResult`, file format ``planecal-rig``), :mod:`.calibrate`
(:func:`calibrate_rig`).
"""


from .calibrate import calibrate_rig
from .data import DisconnectedRigError, UnmatchedFramesError, visibility_components
from .initialise import RigInit, complete_block, initialize_rig
from .initialise import _resect_from_planes as _resect_from_planes  # used by the tests
from .results import RIG_FORMAT, RIG_RESULT_FORMAT, RIG_VERSION, PoseCovariance, RigCamera, RigResult, pose_covariance

__all__ = [
    "RIG_FORMAT",
    "RIG_RESULT_FORMAT",
    "RIG_VERSION",
    "RigCamera",
    "RigResult",
    "RigInit",
    "PoseCovariance",
    "pose_covariance",
    "DisconnectedRigError",
    "UnmatchedFramesError",
    "calibrate_rig",
    "initialize_rig",
    "complete_block",
    "visibility_components",
]
