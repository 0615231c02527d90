"""Jobs: the one runner (:mod:`.runner`, with :mod:`.options`, :mod:`.outcome` and the ``--resume``
steps in :mod:`.continuation`), the journal that makes streaming resumable, and the resume planner."""
