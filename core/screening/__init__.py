"""Screening (the paper's "first condition"): the criteria, a verdict per
criterion and trial, and re-screening stored trials.
"""
