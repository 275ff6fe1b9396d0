"""``python -m rectify`` is the ``rectify`` command."""

from rectify.cli import main

main()
