"""The size of the paper's target: a 327.5 x 200 mm rectangle, the size its Tables I-II imply
at the 480 mm desired distance (ERRATA.md §3). The one definition for the world model
(``sim.scene.RectangleTarget``) and the pose-based baseline (``control.PBVS``)."""

TARGET_WIDTH_M = 0.3275
TARGET_HEIGHT_M = 0.2000
