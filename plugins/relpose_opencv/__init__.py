"""Built-in plugin relpose_opencv (being written)."""
