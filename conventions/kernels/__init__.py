"""Compiled kernels: the only package of ``conventions`` that imports numba or llvmlite.

Every kernel here is the compiled twin of a NumPy definition elsewhere in the package (the
readable reference that the docs and the paper audit point to); the tests check each twin
against its definition for every registered model and rotation system.
"""
