"""Built-in plugin retrieval_anyloc (being written)."""
