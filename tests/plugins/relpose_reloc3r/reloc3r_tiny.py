"""A tiny random-weight Reloc3r with the released key layout (fast enough for unit tests)."""

import torch

from lsgsfw_plugins.relpose_reloc3r.network import Reloc3rArchitecture, Reloc3rNet

TINY = Reloc3rArchitecture(
    enc_embed_dim=32, enc_depth=2, enc_num_heads=2, dec_embed_dim=24, dec_depth=6, dec_num_heads=2, head_width=32
)


def tiny_network(seed: int = 0) -> Reloc3rNet:
    torch.manual_seed(seed)
    return Reloc3rNet(TINY).eval()
