"""Programs around the flight software: the ``adcs`` command and its tools."""
