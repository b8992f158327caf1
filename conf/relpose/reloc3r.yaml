# Reloc3r relative rotation + decoder cross-attention centre match; needs relpose.checkpoint (Reloc3r-512.pth).
defaults:
  - reloc3r_schema
  - _self_
