"""The ``cartpos`` command line: one module per subcommand, collected by :mod:`.main`."""
