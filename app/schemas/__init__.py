"""Input and output schemas shared by the form, the REST API, the CLI and batch import."""
