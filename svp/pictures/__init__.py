"""Pictures of a plan, so people can judge it by looking (paper Fig. 3, 4, 5 and 9).

* :mod:`svp.pictures.plan`: ``plan.png``, the top-down plan (Fig. 5), drawn on the shared map
  of :mod:`svp.pictures.maps` with :mod:`svp.pictures.labels`, the pointing triangle's angles
  (:mod:`svp.pictures.triangle`) and the route directions (:mod:`svp.pictures.route`).
* :mod:`svp.pictures.views`: ``visitor_views.png`` / ``guide_views.png``, what each agent
  sees of the pointed landmark (Fig. 4 and 9), rendered with pyrender.
* :mod:`svp.pictures.slice`: ``slice_<landmark>_<height>.png``, one visibility grid layer
  over the floor plan (Fig. 3).
* :mod:`svp.pictures.write`: all of a plan's pictures at once (the guide agent's demo and
  ``svp render``, whose command line is :mod:`svp.cli`'s).

Drawing uses matplotlib's Agg canvas through ``Figure`` objects (no pyplot state), so it runs
headless and in threads. Nothing is re-exported here: import the module that does the work.
"""
