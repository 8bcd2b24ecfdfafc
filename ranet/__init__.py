"""ranet."""
