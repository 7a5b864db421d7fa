"""The ``fuzzytune`` command line: the only place that prints or exits."""
