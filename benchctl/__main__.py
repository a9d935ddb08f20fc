"""``python -m benchctl`` entry point."""

from benchctl.cli import main

if __name__ == "__main__":
    main()
