class JamicbotError(Exception): """Base of jamicbot's own errors."""
class UsageError(JamicbotError): """Bad input from the user (file, field, value); the CLI exits 2."""
