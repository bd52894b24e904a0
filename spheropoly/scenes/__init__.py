"""scenes layer (see DESIGN.md)."""
