"""One module per command (or command group); each exposes ``COMMANDS``,
which :mod:`runner.cli` adds to the ``gst`` group.  A module is named after
its command (``run.py``: ``gst run``), and one that adds to another module's
group after that one (``pose_garment.py``: ``gst pose garment``): ``gst
NAME`` imports only those.  Nothing else imports a command module: what a
command shares with a script or a test lives in the library or in the
runner's own modules (:mod:`runner.engine`, ...)."""
