"""Errors shared by every layer of jamicbot."""


class JamicbotError(Exception):
    """Base of jamicbot's own errors."""


class UsageError(JamicbotError):
    """Bad input from the user (file, field, value); the CLI prints one line and exits 2."""
