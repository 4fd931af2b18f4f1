"""Identification: the trial set at the identification sample time, subspace and
structured estimation, the LIM, its input map, its model checks and analysis,
the coupled refinement and the export.
"""
