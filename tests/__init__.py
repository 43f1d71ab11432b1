"""jamicbot test suite."""
