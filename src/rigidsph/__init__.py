"""rigidsph."""
