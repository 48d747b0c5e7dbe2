"""The application layer.

Run folders and plots, recordings, sweeps, validation and the command line.  Imports
every layer below it.
"""
