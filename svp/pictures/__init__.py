"""Pictures of a plan, so people can judge it by looking (paper Fig. 3, 4, 5 and 9), drawn on
matplotlib's Agg canvas through ``Figure`` objects (no pyplot state), so headless and in threads.
Nothing is re-exported: import the module that draws a picture (:mod:`svp.pictures.write`: all).
"""
