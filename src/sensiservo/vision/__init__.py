"""Vision: the camera model and the visual sensing on images (docs/vision.md).

``camera`` (pinhole + Brown distortion), and the extraction pipeline by stage: ``detect``
(candidate quadrilaterals), ``refine`` (sub-pixel edges, lines, corners), ``identity``
(which quadrilateral is the target, corner labels A-D), ``tracking`` (the local search of
the closed loop), composed by ``extract`` (``extract``, ``track``, ``Extraction``,
``ExtractParams``); ``overlay`` draws a result; ``markers`` detects ArUco and AprilTag
fiducial markers with sub-pixel corners.
"""

from .camera import Camera

__all__ = ["Camera"]
