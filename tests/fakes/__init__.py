"""Fakes shared by unit tests, system tests and benchmarks."""
