"""``python -m sensiservo.cli``."""

from . import app

app()
