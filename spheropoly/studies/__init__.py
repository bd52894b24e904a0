"""studies layer (see docs/architecture.md): campaigns of clogs, sweeps over scenes."""
