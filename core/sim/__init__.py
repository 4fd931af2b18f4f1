"""Simulation of trials on a plant: designed inputs in, output deviations out.
"""
