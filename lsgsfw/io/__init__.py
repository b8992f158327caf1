"""File formats. One module per format; heavy imports (cv2) happen inside the functions.

- :mod:`.ply`: Inria 3DGS PLY maps (``read_ply``, ``write_ply``)
- :mod:`.colmap`: COLMAP sparse models, text and binary (``read_model``, ``write_model``, ``pinhole_camera``)
- :mod:`.undistort`: OpenCV undistortion of distorted COLMAP cameras (``Undistorter``)
- :mod:`.images`: image files (``read_image``, ``write_image``)
- :mod:`.transforms_json`: NeRF ``transforms.json`` (``read_transforms_json``, ``write_transforms_json``)
- :mod:`.query_list`: hloc ``query_list_with_intrinsics.txt`` (``read_query_list``, ``write_query_list``)
- :mod:`.image_loader`: lazy, picklable image loaders for views
- :mod:`.atomic`: write-then-rename (``write_text_atomic``, ``write_json_atomic``, ``replacing``)
- :mod:`.jsonable`: plain JSON values of nested results (``jsonable``: numpy scalars, NaN as None)
- :mod:`.errors`: ``FormatError`` — every message names the file and the problem
"""

from .errors import FormatError

__all__ = ["FormatError"]
