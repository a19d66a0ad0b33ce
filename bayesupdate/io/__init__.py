"""The edge that reads and writes files.

NASTRAN bulk data, universal files, JSON test data, matrix cases, TOML case files and
output directories.
"""
