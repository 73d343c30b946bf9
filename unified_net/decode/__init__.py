"""Raw network outputs -> typed per-frame results (the parser, a loop over the tasks' codecs)."""
