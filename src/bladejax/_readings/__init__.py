"""What a study reads from the solves: sensor models and their measurement, the case layout of a
study, POD fits and the statistics of a Monte Carlo study.
"""
