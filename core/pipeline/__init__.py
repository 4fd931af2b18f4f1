"""The method end to end over a store: identify, merge, validate and export from
stored trials, the batch campaign and the selection experiment.
"""
