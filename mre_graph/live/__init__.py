"""``mre watch``: a live patch.

One render loop owns the session and its GL context (:mod:`.loop`): it watches the
patch and the files its nodes read, reloads and re-renders on every save, and
publishes what it computed as immutable :class:`~.buffers.Buffer` snapshots
(:mod:`.hub`). The optional web server (:mod:`.server`, the ``serve`` extra) only
serves bytes from the latest snapshot and never touches GL.
"""
