"""The solvers: the steady-state interface, a window's features, the IMEX time integrator, the
Anderson-accelerated period map, the harmonic balance and its Fourier and block-circulant
algebra.
"""
