"""Built-in plugin refine_laplacian (being written)."""
