"""The ``stereotrack`` subcommands: each module turns parsed arguments into work and a report
on stdout, and returns the exit status. ``stereotrack.sim.cli`` parses and dispatches."""
