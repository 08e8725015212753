"""The output layer: what a render writes and where, below every front end (``mre render``,
``mre watch``, the Ray driver) and above the session.

- :mod:`.naming`: output and frame file names, which outputs a render writes;
- :mod:`.writers`: images to PNG/EXR files, frames in parallel and committed in order;
- :mod:`.sequence`: the frame loop from the read-back pipeline into the writers;
- :mod:`.progress`: the progress bar.

Videos (:mod:`mre_graph.video`) sit beside it, on the same layer.
"""
