"""Numba kernels on flat arrays: laws, contact (narrow phase), broadphase, integrate.

Nothing here imports from the layers above or raises; see DESIGN.md, Layers."""
