"""`python -m mis ...`: the same as the `mis` command (interpreter/cli.py)."""

from mis.interpreter.cli import main

if __name__ == "__main__":
    main()
