"""The vocabulary every stage shares: errors, trials and their verdicts, input
signals, output deviations, the environment, resource estimates, user text,
output files and the ports a store implements. Imports nothing else of lim.
"""
