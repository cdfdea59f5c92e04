#!/usr/bin/env bash
# Set up .venv (first run only) and run the test suite on the CPU. Extra arguments go to pytest.
source "$(dirname "${BASH_SOURCE[0]}")/_venv.sh"
python -m ruff check .
python -m pytest -rs "$@"
