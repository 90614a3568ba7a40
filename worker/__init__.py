"""The Celery worker (issue 5)."""
