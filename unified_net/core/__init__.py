"""The vocabulary, typed results and samples, config validation, safe outputs, signals and letterboxing that every stage shares."""
