"""The only readers and writers: run folders, outputs, parameter files, atomic writes, shipped data."""
