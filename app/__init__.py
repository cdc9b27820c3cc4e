"""HIPSTRESS web application, REST API and command-line interface."""
