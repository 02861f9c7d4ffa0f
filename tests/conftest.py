"""Shared pytest configuration. Fakes live next to the tests that use them."""
