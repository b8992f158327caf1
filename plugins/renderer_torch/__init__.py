"""Built-in plugin renderer_torch (being written)."""
