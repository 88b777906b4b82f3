"""The ``flexride`` command line: the parser and the node commands (:mod:`.commands`), the
checks and guard every command runs through (:mod:`.checks`), and one module per command
family (:mod:`.studies`, :mod:`.spectral`, :mod:`.sweep`).  ``python -m flexride_ros.cli``
runs it."""
