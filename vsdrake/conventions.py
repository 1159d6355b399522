"""The one set of conventions used everywhere in vsdrake.

Frames
    ``W`` world, ``O`` object (target) frame, ``C`` camera frame. In the camera frame z is the
    optical axis pointing forward, x points right and y down; a point in front of the camera
    has ``Z > 0``. ``F_i``, ``F_f``, ``F_a`` are the initial, final (desired) and auxiliary
    camera frames of a task.

Poses
    ``X_AB`` is the pose of frame B in frame A as a 4x4 homogeneous matrix (numpy) or a
    ``pydrake.math.RigidTransform``; ``p_AB`` / ``R_AB`` its translation / rotation;
    ``p_A = X_AB p_B``. Metres and radians everywhere; degrees only in keys ending ``_deg``.
    Vector form of a pose on ports and in logs: ``[qw, qx, qy, qz, x, y, z]`` (Drake's floating
    base order: unit quaternion first, then position).

Velocities
    Drake's spatial-velocity order ``V = [omega; v]`` (angular first). ``V_WC_C`` is the
    camera's spatial velocity in the world, expressed in the camera frame C (a body twist).
    The paper writes ``w = [v; omega]``; vsdrake converts at the boundary only (never inside).

Image coordinates
    The coordinates that the intrinsic matrix ``K`` defines, ``p~ = K [X/Z, Y/Z, 1]^T``: pixels
    for a real ``K``, metres on the sensor for the paper's ``K = diag(f, f, 1)``. ``u`` right,
    ``v`` down. ``image_bounds = [[u_min, u_max], [v_min, v_max]]``. Feature vectors on ports
    are stacked ``[u_1, v_1, u_2, v_2, ...]`` (2N).

Plane
    The target plane ``{X : n_i^T X = d_i}`` in ``F_i`` with ``|n_i| = 1``, ``d_i > 0``: ``n_i``
    points from the camera into the object.
"""

#: Vector layout of a pose on ports and in logs.
POSE_VECTOR_LAYOUT = ("qw", "qx", "qy", "qz", "x", "y", "z")
#: Layout of a spatial velocity (Drake order).
SPATIAL_VELOCITY_LAYOUT = ("wx", "wy", "wz", "vx", "vy", "vz")
