"""Built-in plugin relpose_opencv: classical relative pose (SIFT, essential matrix), no weights.

Registers the relpose option ``opencv`` (the default) with schema :class:`OpenCVRelPoseConfig`.
"""

from lsgsfw.plugin import hookimpl

from .config import OpenCVRelPoseConfig


@hookimpl
def lsgsfw_register(registry):
    def factory(cfg):
        from .relpose import OpenCVRelPose  # cv2 is imported only when the component is built

        return OpenCVRelPose(cfg)

    registry.add("relpose", "opencv", factory, OpenCVRelPoseConfig)
