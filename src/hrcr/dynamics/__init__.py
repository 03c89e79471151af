"""Euler–Lagrange dynamics: symbolic derivation (:mod:`.derive`), generated per-section
kernels (:mod:`._generated`) and the evaluated model (:mod:`.model`)."""
