"""Contract test suites, one per component kind; subclass them in a plugin's tests."""
