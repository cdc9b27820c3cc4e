"""Configuration, database, security and logging shared by the whole application."""
