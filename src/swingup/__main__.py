"""``python -m swingup``: the same command line as ``swingup``."""

from swingup.app.cli import app

if __name__ == "__main__":
    app(prog_name="swingup")
