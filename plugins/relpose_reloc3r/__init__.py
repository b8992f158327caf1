"""Built-in plugin relpose_reloc3r: the Reloc3r network with cross-attention centre matching.

Registers the relpose option ``reloc3r`` with schema :class:`Reloc3rRelPoseConfig`. Weights are
not bundled: ``relpose.checkpoint`` must point at a released checkpoint (see ``checkpoint.py``).
"""

from lsgsfw.plugin import hookimpl

from .config import Reloc3rRelPoseConfig


@hookimpl
def lsgsfw_register(registry):
    def factory(cfg):
        from .relpose import Reloc3rRelPose  # torch model code is imported only when built

        return Reloc3rRelPose.from_checkpoint(cfg)

    registry.add("relpose", "reloc3r", factory, Reloc3rRelPoseConfig)
