"""``python -m flexride_ros.cli``: the ``flexride`` command."""

import sys

from flexride_ros.cli.commands import main

sys.exit(main())
