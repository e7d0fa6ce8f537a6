"""The studies users run: sweeps, Monte Carlo studies, the crack surrogate, identification and
forced-response curves.
"""
