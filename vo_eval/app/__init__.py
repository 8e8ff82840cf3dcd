"""Library entry points of the commands: one function per command, returning a result."""
