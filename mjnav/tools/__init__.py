"""Tools on top of every layer: speed reports (:mod:`mjnav.tools.perf`,
:mod:`mjnav.tools.perf_train`) and headless episode video (the GL context in
:mod:`mjnav.tools.gl`, the scene overlays in :mod:`mjnav.tools.scene`, MP4 streaming
in :mod:`mjnav.tools.video`)."""
