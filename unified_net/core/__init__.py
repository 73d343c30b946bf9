"""The vocabulary, typed results, config validation, safe outputs, signals and letterboxing that every stage shares."""
