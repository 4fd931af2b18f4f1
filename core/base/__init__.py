"""The vocabulary every stage shares: errors, trials and their verdicts, input
signals, output deviations, the environment, resource estimates, user text and
output files. Imports nothing else of lim.
"""
