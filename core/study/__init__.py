"""Studies that design and run experiments: dynamics, input design, sweeps, test
plans for the lake and measured trials.
"""
