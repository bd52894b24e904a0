"""Data-only package: the shape library's outline files, installed as spheropoly.shape_library."""
