"""Drawing the face: the shared geometry (:mod:`avdb.render.face`), a small raster back end and
the ``.mp4`` writer (front view + profile, H.264 + AAC through PyAV)."""
