"""Byte-level device emulators on pseudo-terminals, for tests and the bench."""
