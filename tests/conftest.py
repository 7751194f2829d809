"""Session-wide test configuration.

The session loads hundreds of pythonfmu FMU instances and exits normally: the FMUs' own
teardown (components/fmi/teardown.py) makes that safe, so a crash at exit is a finding."""
