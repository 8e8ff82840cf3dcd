"""Readers and writers: files and logs in, core objects out; results out to files."""
