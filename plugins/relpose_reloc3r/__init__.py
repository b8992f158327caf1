"""Built-in plugin relpose_reloc3r (being written)."""
