"""Example third-party lsgsfw plugin: the ``reference_rotation`` RelPose baseline."""

from dataclasses import dataclass

from lsgsfw.plugin import hookimpl


@dataclass
class ReferenceRotationConfig:
    """Config schema of ``relpose=reference_rotation``."""

    name: str = "reference_rotation"
    downscale: int = 4  # images are compared at 1/downscale resolution


@hookimpl
def lsgsfw_register(registry):
    def factory(cfg):
        from .relpose import ReferenceRotationRelPose

        return ReferenceRotationRelPose(downscale=cfg.downscale)

    registry.add("relpose", "reference_rotation", factory, ReferenceRotationConfig)
