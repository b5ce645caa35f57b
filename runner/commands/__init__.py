"""One module per command (or command group); each exposes ``COMMANDS``,
which :mod:`runner.cli` adds to the ``gst`` group.  Nothing else imports a
command module: what a command shares with a script or a test lives in the
library or in the runner's own modules (:mod:`runner.engine`, ...)."""
