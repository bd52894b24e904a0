"""Pictures: shape previews, silo snapshots and plots (matplotlib, Agg backend)."""
