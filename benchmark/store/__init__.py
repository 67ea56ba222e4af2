"""A results folder on disk: its files opened safely, its lock, its rows and trajectories, its metadata.

The lowest role of the harness (above :mod:`benchmark.contract` and :mod:`benchmark.tables`):
it knows the results' columns and the folder's files, and nothing about how a run is made.
"""
