"""scenes layer (see docs/architecture.md)."""
