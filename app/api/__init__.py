"""REST API ``/api/v1`` and the dependencies shared with the HTML pages."""
