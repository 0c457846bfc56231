"""Tools on top of every layer: speed reports (:mod:`mjnav.tools.perf`,
:mod:`mjnav.tools.perf_train`) and headless episode video (:mod:`mjnav.tools.render`)."""
