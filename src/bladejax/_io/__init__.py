"""Results: summaries, figures, netCDF, and the result objects with their files.
"""
