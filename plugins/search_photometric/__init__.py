"""Built-in plugin search_photometric (being written)."""
