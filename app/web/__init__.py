"""HTML pages (Jinja2 templates, our own CSS, no JavaScript framework)."""
